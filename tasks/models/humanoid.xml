<!-- The humanoid: torso, head, two-part abdomen, pelvis, legs with three-hinge hips, knees and
     two-hinge ankles, arms with two-hinge shoulders and elbows; 21 hinges in all. The structure,
     geom sizes, joint axes, ranges, damping, stiffness, armature and gears are those of the
     standard MuJoCo humanoid as IsaacGymEnvs uses it (density 1000, about 40.8 kg). Written for
     sdkre's MJCF loader; sdkre's ground replaces the floor plane. -->
<mujoco model="humanoid">
  <compiler angle="degree"/>
  <default>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
    <default class="body">
      <geom type="capsule" friction="1.0" contype="1" conaffinity="1"/>
      <joint type="hinge" damping="0.1" stiffness="5" armature="0.007" limited="true"/>
      <default class="big_joint">
        <joint damping="5" stiffness="10" armature="0.01"/>
      </default>
      <default class="bigger_stiff_joint">
        <joint damping="5" stiffness="20" armature="0.01"/>
      </default>
      <default class="big_stiff_joint">
        <joint damping="5" stiffness="20" armature="0.02"/>
      </default>
      <default class="small_joint">
        <joint damping="1" stiffness="2" armature="0.006"/>
      </default>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="100 100 0.2"/>
    <body name="torso" pos="0 0 1.5" childclass="body">
      <freejoint name="root"/>
      <geom name="torso" fromto="0 -.07 0 0 .07 0" size=".07"/>
      <geom name="upper_waist" fromto="-.01 -.06 -.12 -.01 .06 -.12" size=".06"/>
      <body name="head" pos="0 0 .19">
        <geom name="head" type="sphere" size=".09"/>
      </body>
      <body name="lower_waist" pos="-.01 0 -.26" quat="1 0 -.002 0">
        <geom name="lower_waist" fromto="0 -.06 0 0 .06 0" size=".06"/>
        <joint name="abdomen_z" pos="0 0 .065" axis="0 0 1" range="-45 45" class="big_stiff_joint"/>
        <joint name="abdomen_y" pos="0 0 .065" axis="0 1 0" range="-75 30" class="bigger_stiff_joint"/>
        <body name="pelvis" pos="0 0 -.165" quat="1 0 -.002 0">
          <joint name="abdomen_x" pos="0 0 .1" axis="1 0 0" range="-35 35" class="big_joint"/>
          <geom name="butt" fromto="-.02 -.07 0 -.02 .07 0" size=".09"/>
          <body name="right_thigh" pos="0 -.1 -.04">
            <joint name="right_hip_x" axis="1 0 0" range="-45 15" class="big_joint"/>
            <joint name="right_hip_z" axis="0 0 1" range="-60 35" class="big_joint"/>
            <joint name="right_hip_y" axis="0 1 0" range="-120 45" class="bigger_stiff_joint"/>
            <geom name="right_thigh" fromto="0 0 0 0 .01 -.34" size=".06"/>
            <body name="right_shin" pos="0 .01 -.403">
              <joint name="right_knee" pos="0 0 .02" axis="0 -1 0" range="-160 2"/>
              <geom name="right_shin" fromto="0 0 0 0 0 -.3" size=".049"/>
              <body name="right_foot" pos="0 0 -.39">
                <joint name="right_ankle_y" pos="0 0 .08" axis="0 1 0" range="-50 50" class="small_joint"/>
                <joint name="right_ankle_x" pos="0 0 .08" axis="1 0 .5" range="-50 50" class="small_joint"/>
                <geom name="right_right_foot" fromto="-.07 -.02 0 .14 -.04 0" size=".027"/>
                <geom name="left_right_foot" fromto="-.07 0 0 .14 .02 0" size=".027"/>
              </body>
            </body>
          </body>
          <body name="left_thigh" pos="0 .1 -.04">
            <joint name="left_hip_x" axis="-1 0 0" range="-45 15" class="big_joint"/>
            <joint name="left_hip_z" axis="0 0 -1" range="-60 35" class="big_joint"/>
            <joint name="left_hip_y" axis="0 1 0" range="-120 45" class="bigger_stiff_joint"/>
            <geom name="left_thigh" fromto="0 0 0 0 -.01 -.34" size=".06"/>
            <body name="left_shin" pos="0 -.01 -.403">
              <joint name="left_knee" pos="0 0 .02" axis="0 -1 0" range="-160 2"/>
              <geom name="left_shin" fromto="0 0 0 0 0 -.3" size=".049"/>
              <body name="left_foot" pos="0 0 -.39">
                <joint name="left_ankle_y" pos="0 0 .08" axis="0 1 0" range="-50 50" class="small_joint"/>
                <joint name="left_ankle_x" pos="0 0 .08" axis="1 0 .5" range="-50 50" class="small_joint"/>
                <geom name="left_left_foot" fromto="-.07 .02 0 .14 .04 0" size=".027"/>
                <geom name="right_left_foot" fromto="-.07 0 0 .14 -.02 0" size=".027"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_upper_arm" pos="0 -.17 .06">
        <joint name="right_shoulder1" axis="2 1 1" range="-90 70" class="big_joint"/>
        <joint name="right_shoulder2" axis="0 -1 1" range="-90 70" class="big_joint"/>
        <geom name="right_upper_arm" fromto="0 0 0 .16 -.16 -.16" size=".04 .16"/>
        <body name="right_lower_arm" pos=".18 -.18 -.18">
          <joint name="right_elbow" axis="0 -1 1" range="-90 50" class="small_joint"/>
          <geom name="right_lower_arm" fromto=".01 .01 .01 .17 .17 .17" size=".031"/>
          <body name="right_hand" pos=".18 .18 .18">
            <geom name="right_hand" type="sphere" size=".04"/>
          </body>
        </body>
      </body>
      <body name="left_upper_arm" pos="0 .17 .06">
        <joint name="left_shoulder1" axis="-2 1 -1" range="-90 70" class="big_joint"/>
        <joint name="left_shoulder2" axis="0 -1 -1" range="-90 70" class="big_joint"/>
        <geom name="left_upper_arm" fromto="0 0 0 .16 .16 -.16" size=".04 .16"/>
        <body name="left_lower_arm" pos=".18 .18 -.18">
          <joint name="left_elbow" axis="0 -1 -1" range="-90 50" class="small_joint"/>
          <geom name="left_lower_arm" fromto=".01 -.01 .01 .17 -.17 .17" size=".031"/>
          <body name="left_hand" pos=".18 -.18 .18">
            <geom name="left_hand" type="sphere" size=".04"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="abdomen_z" joint="abdomen_z" gear="67.5"/>
    <motor name="abdomen_y" joint="abdomen_y" gear="67.5"/>
    <motor name="abdomen_x" joint="abdomen_x" gear="67.5"/>
    <motor name="right_hip_x" joint="right_hip_x" gear="45"/>
    <motor name="right_hip_z" joint="right_hip_z" gear="45"/>
    <motor name="right_hip_y" joint="right_hip_y" gear="135"/>
    <motor name="right_knee" joint="right_knee" gear="90"/>
    <motor name="right_ankle_y" joint="right_ankle_y" gear="22.5"/>
    <motor name="right_ankle_x" joint="right_ankle_x" gear="22.5"/>
    <motor name="left_hip_x" joint="left_hip_x" gear="45"/>
    <motor name="left_hip_z" joint="left_hip_z" gear="45"/>
    <motor name="left_hip_y" joint="left_hip_y" gear="135"/>
    <motor name="left_knee" joint="left_knee" gear="90"/>
    <motor name="left_ankle_y" joint="left_ankle_y" gear="22.5"/>
    <motor name="left_ankle_x" joint="left_ankle_x" gear="22.5"/>
    <motor name="right_shoulder1" joint="right_shoulder1" gear="67.5"/>
    <motor name="right_shoulder2" joint="right_shoulder2" gear="67.5"/>
    <motor name="right_elbow" joint="right_elbow" gear="45"/>
    <motor name="left_shoulder1" joint="left_shoulder1" gear="67.5"/>
    <motor name="left_shoulder2" joint="left_shoulder2" gear="67.5"/>
    <motor name="left_elbow" joint="left_elbow" gear="45"/>
  </actuator>
</mujoco>
