<!-- Deliverer alone on a ground plane (trussim). Loads by itself for inspection and tests. -->
<mujoco model="deliverer scene">
  <include file="deliverer.xml"/>

  <option timestep="0.004" integrator="implicitfast"/>

  <statistic center="0 0 0.4" extent="1.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="140" elevation="-20"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0"
      width="512" height="3072"/>
    <texture name="groundplane" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
      reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <!-- Ground: contype 2 (bit 1), touches chassis, parts and arms (bits 0, 2, 3). -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="2"
      conaffinity="13"/>
  </worldbody>
</mujoco>
