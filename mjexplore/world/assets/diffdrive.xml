<!--
  Differential-drive robot for mjexplore, after MuJoCo's model/car/car.xml.

  Two driven wheels on hinge joints with velocity actuators (torque-limited), two frictionless ball
  casters, a LiDAR site above the body. The sizes written here are the defaults of
  mjexplore.robot.RobotParams; robot_spec() overwrites wheel, track and actuator values from the
  dataclass, so the dataclass is the single source of truth. The ring of rangefinders is added by
  mjexplore.lidar because its beam count is a run-time option.

  Collision bits: 1 = bodies (chassis against walls, teammates' chassis and the floor), 2 = ground (wheels
  and casters against the floor alone; the world builder gives the floor contype 2, conaffinity 3). Each
  wheel touches the floor through a sphere of its radius (one contact point, the cheapest pair MuJoCo
  has) and shows a cylinder that collides with nothing. Only chassis meet walls and each other: a wheel
  sphere pokes 1 cm out of the footprint, and one that could touch a teammate's chassis climbed it.

  Frame: x forward, y left, z up; the base body origin sits on the wheel axle.
  The scan plane (site "lidar") is above every robot geom, so teammates do not show up in the maps.
-->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="diffdrive">
      <joint damping="0.005" armature="0.002"/>
      <geom rgba="0.2 0.45 0.8 1" contype="1" conaffinity="1"/>
      <default class="wheel">
        <geom type="sphere" size="0.05" mass="0.4" friction="1.2 0.02 0.001" condim="3" contype="2"
              conaffinity="0" group="3" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="wheel_visual">
        <geom type="cylinder" size="0.05 0.015" mass="0" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="caster">
        <!-- condim 1: frictionless, like a ball caster that rolls freely in every direction -->
        <geom type="sphere" size="0.02" mass="0.05" condim="1" priority="1" contype="2" conaffinity="0"
              rgba="0.6 0.6 0.6 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="diffdrive" pos="0 0 0.05">
      <freejoint name="root"/>
      <geom name="chassis" type="cylinder" size="0.2 0.035" pos="0 0 0.035" mass="8"/>
      <geom name="nose" type="box" size="0.04 0.04 0.005" pos="0.14 0 0.072" mass="0.01" rgba="0.9 0.6 0.1 1"
            contype="0" conaffinity="0"/>
      <geom name="caster_front" class="caster" pos="0.15 0 -0.03"/>
      <geom name="caster_rear" class="caster" pos="-0.15 0 -0.03"/>
      <site name="lidar" pos="0 0 0.2" size="0.01"/>
      <body name="left_wheel" pos="0 0.16 0" zaxis="0 1 0">
        <joint name="left_wheel" type="hinge" axis="0 0 1"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_wheel_visual" class="wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.16 0" zaxis="0 1 0">
        <joint name="right_wheel" type="hinge" axis="0 0 1"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_wheel_visual" class="wheel_visual"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_motor" joint="left_wheel" kv="2.0" ctrlrange="-20 20" forcerange="-1.5 1.5"/>
    <velocity name="right_motor" joint="right_wheel" kv="2.0" ctrlrange="-20 20" forcerange="-1.5 1.5"/>
  </actuator>
</mujoco>
