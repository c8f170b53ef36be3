"""Stage 9, pictures: offscreen MuJoCo renders (`render`), map panels and H.264 video (`video`), and the
`recorder` that films a mission."""
