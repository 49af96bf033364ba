<!--
  Hammer lab (notebook 08): a pincer hand, a hammer lying on a table, and a nail sticking out of a wooden
  block. Primitives only, written for rlkit (the layout follows Meta-World's sawyer_hammer: a horizontal
  nail in a block, driven by pushing the hammer head into it; success = the nail's slide joint past a depth).

  Frame: x is the strike direction (towards the block), z is up, the table top is z = 0.

  Bodies and joints (qpos order: the nail comes first in the file):
    nail      nail_slide along +x, range 0..0.05 m (depth into the block); 0 = its head 5 cm out, at z 0.07
    hand      3 slide joints hand_x, hand_y, hand_z; site "grip" is the point between the pads
    fingers   finger_l (range -0.04..0, closes along +x), finger_r (0..0.04, closes along -x)
    hammer    a free joint (xyz, quat w x y z), lying along y: a wooden handle (capsule, 0.13 kg) with a flat
              grip section next to the head (box, 0.02 kg; site "handle" is its centre) and a steel head
              (a 10 x 4 x 4 cm box, 0.3 kg) at the +y end whose +x end is the flat striking face (site
              "face"). The nail's head is a 3 cm disc: face and nail meet flat when they are within about
              3 cm of each other across the strike.
              The grip section sits at the hammer's centre of mass (within 2 mm): a held hammer hangs level.

  Actuators (ctrl order):
    0..2  velocity servos on the hand joints, ctrl in m/s, force = clip(kv (ctrl - qdot), +-30 N)
    3..4  force motors on the fingers (gear 25 N; ctrl +1 closes both, -1 opens both), as Meta-World's
          gripper effort (the env ramps the command, see rlkit/envs/hammer.py)
  The hand and fingers are gravity-compensated (gravcomp 1): a zero command holds the empty hand still
  (a held hammer makes it sink about 1.5 cm/s, mg / kv).

  Finger pads are capsules with soft-finger friction (condim 6: sliding 2.0, torsional 0.02, rolling 0.05)
  and stiff contacts (solimp 0.99), so a pinch holds the hammer against the blow on the nail; impratio 3
  stiffens friction against slow creep. Box-on-box pads hold as well but cost about twice the CPU.

  The nail resists with Coulomb friction (frictionloss 1.5 N: a resting or leaning hammer does not move it)
  plus damping (3 N s/m). A free hammer swung into it drives it 0 cm at 0.1 m/s, 1.5 cm at 0.3 m/s and
  4.4 cm at 1 m/s; a push by the hand (up to 30 N) drives it all the way. Only the hammer head collides
  with the nail (collision bits below). With 5 N and 10 N s/m, a touch moves it too little to be noticed:
  PPO learns to carry the hammer to within a centimetre of the nail and park it there.

  Collision bits (contype / conaffinity): 1 world (table, block), 2 hand, 4 hammer, 8 nail.
    world 1/6, hand 2/5, handle 4/3, head 4/11, nail 8/0: hand-world, hand-hammer, hammer-world and
    head-nail collide; neither the hand nor the handle ever touches the nail.

  Physics: timestep 0.005 s (the env steps 8 of these per 25 Hz control step), implicitfast integrator
  (the velocity servos' kv and the joint damping are integrated implicitly), pyramidal cone, impratio 3,
  contact solref 0.02. A 0.01 s timestep runs 1.4x faster, but grasps break far more often under
  exploration noise (a scripted grasp-lift-hit with action noise 0.3 succeeds 20% of the time instead of
  95%), and PPO then learns to drag the hammer instead of lifting it.
-->
<mujoco model="hammer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" impratio="3"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <default>
    <geom friction="1.0 0.005 0.0001" solref="0.02 1"/>
    <default class="hand">
      <geom contype="2" conaffinity="5" rgba="0.25 0.25 0.3 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" mass="0" rgba="0.3 0.3 0.35 1"/>
    </default>
    <default class="pad">
      <geom contype="2" conaffinity="5" friction="2.0 0.02 0.05" condim="6" solimp="0.99 0.999 0.001" rgba="0.8 0.3 0.2 1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.6 0.65" rgb2="0.45 0.5 0.55" width="256"
             height="256"/>
    <material name="grid" texture="grid" texrepeat="6 6" reflectance="0.05"/>
  </asset>

  <worldbody>
    <light pos="0.1 -0.3 1.2" dir="0 0.2 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="side" pos="0.12 -0.75 0.35" xyaxes="1 0 0 0 0.42 0.91"/>
    <camera name="top" pos="0.12 0.1 0.9" xyaxes="1 0 0 0 1 0"/>

    <geom name="table" type="plane" size="0.6 0.6 0.01" material="grid" contype="1" conaffinity="6"/>

    <!-- the wooden block: its front face is at x = 0.27; the nail sits at y = 0.13, z = 0.07 -->
    <geom name="block" type="box" pos="0.32 0.13 0.1" size="0.05 0.1 0.1" rgba="0.62 0.45 0.27 1"
          contype="1" conaffinity="6"/>

    <!-- the nail: its head starts 5 cm in front of the block; nail_slide is the depth driven in -->
    <body name="nail" pos="0.22 0.13 0.07">
      <joint name="nail_slide" type="slide" axis="1 0 0" range="0 0.05" damping="3" frictionloss="1.5"
             armature="0.05"/>
      <geom name="nail_head" type="cylinder" size="0.015 0.003" euler="0 1.5708 0" mass="0.01"
            rgba="0.75 0.75 0.78 1" contype="8" conaffinity="0"/>
      <geom name="nail_shaft" type="cylinder" fromto="0.003 0 0 0.09 0 0" size="0.003" mass="0.005"
            rgba="0.7 0.7 0.72 1" contype="0" conaffinity="0"/>
      <site name="nail_head" pos="-0.003 0 0" size="0.004" rgba="1 1 0 1"/>
    </body>

    <!-- the hand: three slide joints; "grip" is the centre between the pads -->
    <body name="hand" pos="0 0 0" gravcomp="1">
      <joint name="hand_x" type="slide" axis="1 0 0" range="-0.15 0.3" damping="2" armature="0.1"/>
      <joint name="hand_y" type="slide" axis="0 1 0" range="-0.2 0.3" damping="2" armature="0.1"/>
      <joint name="hand_z" type="slide" axis="0 0 1" range="0.015 0.3" damping="2" armature="0.1"/>
      <geom name="palm" class="hand" type="box" pos="0 0 0.025" size="0.05 0.02 0.008" mass="0.5"/>
      <geom name="wrist" class="hand" type="cylinder" pos="0 0 0.07" size="0.012 0.037" mass="0.05"/>
      <site name="grip" pos="0 0 0" size="0.005" rgba="0 1 0 1"/>
      <!-- each finger: a visual plate down from the palm and a round pad (a capsule along y) at its tip -->
      <body name="finger_l" gravcomp="1">
        <joint name="finger_l" type="slide" axis="1 0 0" range="-0.04 0" damping="40" armature="0.2"/>
        <geom name="finger_l" class="visual" type="box" pos="-0.008 0 0.011" size="0.003 0.016 0.007"/>
        <geom name="pad_l" class="pad" type="capsule" fromto="-0.006 -0.016 0 -0.006 0.016 0" size="0.006"
              mass="0.05"/>
      </body>
      <body name="finger_r" gravcomp="1">
        <joint name="finger_r" type="slide" axis="1 0 0" range="0 0.04" damping="40" armature="0.2"/>
        <geom name="finger_r" class="visual" type="box" pos="0.008 0 0.011" size="0.003 0.016 0.007"/>
        <geom name="pad_r" class="pad" type="capsule" fromto="0.006 -0.016 0 0.006 0.016 0" size="0.006"
              mass="0.05"/>
      </body>
    </body>

    <!-- the hammer, 0.45 kg: a wooden handle along y (0.22 m, 0.15 kg), a steel head at its +y end (0.3 kg) -->
    <body name="hammer" pos="0 0 0.0125">
      <freejoint name="hammer"/>
      <geom name="handle" type="capsule" fromto="0 -0.1 0 0 0.06 0" size="0.0125" mass="0.13"
            rgba="0.85 0.65 0.4 1" contype="4" conaffinity="3"/>
      <geom name="handle_grip" type="box" pos="0 0.085 0" size="0.0125 0.025 0.011" mass="0.02"
            rgba="0.55 0.35 0.2 1" contype="4" conaffinity="3"/>
      <geom name="head" type="box" pos="0 0.13 0.0075" size="0.05 0.02 0.02" mass="0.3"
            rgba="0.4 0.42 0.45 1" contype="4" conaffinity="11"/>
      <site name="handle" pos="0 0.085 0" size="0.005" rgba="0 0 1 1"/>
      <site name="face" pos="0.05 0.13 0.0075" size="0.005" rgba="1 0 0 1"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="hand_x" joint="hand_x" kv="300" forcerange="-30 30" ctrlrange="-0.5 0.5"/>
    <velocity name="hand_y" joint="hand_y" kv="300" forcerange="-30 30" ctrlrange="-0.5 0.5"/>
    <velocity name="hand_z" joint="hand_z" kv="300" forcerange="-30 30" ctrlrange="-0.5 0.5"/>
    <motor name="finger_l" joint="finger_l" gear="25" ctrlrange="-1 1"/>
    <motor name="finger_r" joint="finger_r" gear="-25" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
