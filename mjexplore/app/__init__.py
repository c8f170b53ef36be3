"""Stage 14, the application: the ``mjexplore`` command line (`cli`, flags generated from configs by `cli_args`) and
the verbs that are not a stage of their own (`bench`, `demo`, `goto`, `motion_fit`)."""
