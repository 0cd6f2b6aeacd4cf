<mujoco model="skidsteer scene">
  <include file="skidsteer.xml"/>

  <!-- No geom collides (contype 0 everywhere): skip collision detection altogether. -->
  <option timestep="0.001" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <statistic center="0.3 0 1.3" extent="4.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="-120" elevation="-20"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.3 0.35 0.3"
             rgb2="0.25 0.3 0.25" markrgb="0.6 0.6 0.6" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
  </worldbody>
</mujoco>
