<!-- The ant: a torso sphere with four two-joint legs, with the structure, masses, joint ranges and
     gears of the standard MuJoCo ant as IsaacGymEnvs uses it (capsules of radius 0.08 at density 5,
     hips about z within +-40 degrees, ankles within 30..100 degrees, motors of gear 15). Written
     for sdkre's MJCF loader; sdkre's ground replaces the floor plane. -->
<mujoco model="ant">
  <compiler angle="degree"/>
  <option timestep="0.0083"/>
  <default>
    <joint limited="true" armature="0.01" damping="0.1"/>
    <geom type="capsule" density="5.0" friction="1.0" contype="1" conaffinity="1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="40 40 0.1"/>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom name="torso_geom" type="sphere" size="0.25"/>
      <geom name="aux_1_geom" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
      <geom name="aux_2_geom" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
      <geom name="aux_3_geom" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
      <geom name="aux_4_geom" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
      <body name="front_left_leg" pos="0.2 0.2 0">
        <joint name="hip_1" axis="0 0 1" range="-40 40"/>
        <geom name="left_leg_geom" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
        <body name="front_left_foot" pos="0.2 0.2 0">
          <joint name="ankle_1" axis="-1 1 0" range="30 100"/>
          <geom name="left_ankle_geom" fromto="0 0 0 0.4 0.4 0" size="0.08"/>
        </body>
      </body>
      <body name="front_right_leg" pos="-0.2 0.2 0">
        <joint name="hip_2" axis="0 0 1" range="-40 40"/>
        <geom name="right_leg_geom" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
        <body name="front_right_foot" pos="-0.2 0.2 0">
          <joint name="ankle_2" axis="1 1 0" range="-100 -30"/>
          <geom name="right_ankle_geom" fromto="0 0 0 -0.4 0.4 0" size="0.08"/>
        </body>
      </body>
      <body name="left_back_leg" pos="-0.2 -0.2 0">
        <joint name="hip_3" axis="0 0 1" range="-40 40"/>
        <geom name="back_leg_geom" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
        <body name="left_back_foot" pos="-0.2 -0.2 0">
          <joint name="ankle_3" axis="-1 1 0" range="-100 -30"/>
          <geom name="third_ankle_geom" fromto="0 0 0 -0.4 -0.4 0" size="0.08"/>
        </body>
      </body>
      <body name="right_back_leg" pos="0.2 -0.2 0">
        <joint name="hip_4" axis="0 0 1" range="-40 40"/>
        <geom name="rightback_leg_geom" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
        <body name="right_back_foot" pos="0.2 -0.2 0">
          <joint name="ankle_4" axis="1 1 0" range="30 100"/>
          <geom name="fourth_ankle_geom" fromto="0 0 0 0.4 -0.4 0" size="0.08"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip_1" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_1" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="hip_2" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_2" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="hip_3" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_3" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="hip_4" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_4" gear="15" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
