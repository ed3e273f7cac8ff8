<?xml version="1.0"?>
<!--
  A Shuttle-orbiter-like entry vehicle for the BET testbed (issue 2, DESIGN.md).

  Mass, inertia and reference geometry are orbiter-like; CL/CD are tabulated over
  angle of attack (deg) x Mach 0.3-30: modified-Newtonian flat plate at hypersonic
  speed (L/D ~ 1.0 at alpha = 40 deg), a parabolic polar subsonically (L/D max ~ 5),
  blended through the transonic/supersonic range, with a transonic drag rise.
  Side force is linear in sideslip. There is no propulsion.

  Attitude control is idealized: the FCS computes body moments M = I (commanded angular
  acceleration) + w x (I w) from PD laws, and the aerodynamics applies them (think of
  perfect jets and surfaces). The guidance (Python, sim/guidance.py) writes two
  commands every guidance cycle:
      fcs/alpha-cmd-rad   angle of attack
      fcs/bank-cmd-rad    bank about the Earth-relative velocity vector
  The bank command is rate limited to the reversal roll rate fcs/bank-rate-limit-rad_sec
  (default 5 deg/s; the driver sets it from the scenario before run_ic), then both
  commands are shaped by two first-order lags (bank tau 2.5 s, alpha tau 3 s).
  fcs/attitude-control-mode selects the roll law (the driver sets it before run_ic):
    0 shaped: the lags above and the continuous bank loop below;
    1 rcs:    jet-like stability-axis roll (about the body-fixed axis (cos a, 0, sin a)):
              the roll acceleration is one of {-a, 0, +a}, a = fcs/rcs/roll-accel-rad_sec2,
              switched by a phase-plane law on the raw bank command (rate and attitude
              deadbands, minimum on-time; see the "roll jets" channel). Stability-axis yaw
              and pitch stay continuous.
  Pitch: alpha'' = Kp (alpha_cmd - alpha) - Kd alphadot.
  Lateral: stability-axis roll rate ps = Kmu (mu_cmd - mu), stability-axis yaw rate
  rs = Kbeta beta, body rates p = ps cos(alpha) - rs sin(alpha), r = ps sin(alpha) + rs cos(alpha),
  tracked by a rate loop with bandwidth Krate.
  mu (bank about the velocity) from Euler angles and aerodynamic angles (Stevens & Lewis):
      sin(mu) cos(gamma) = sin(theta) cos(alpha) sin(beta) + sin(phi) cos(theta) cos(beta)
                           - sin(alpha) sin(beta) cos(phi) cos(theta)
      cos(mu) cos(gamma) = sin(theta) sin(alpha) + cos(alpha) cos(phi) cos(theta)
-->
<fdm_config name="orbiter" version="2.0" release="BETA">

  <fileheader>
    <author>BET testbed</author>
    <description>Shuttle-like unpowered entry vehicle with an idealized attitude loop</description>
    <version>1.0</version>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 250.0 </wingarea>
    <wingspan unit="M"> 23.8 </wingspan>
    <chord unit="M"> 12.0 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.0 </vtailarea>
    <vtailarm unit="M"> 0.0 </vtailarm>
    <location name="AERORP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> -10.0 </x> <y> 0.0 </y> <z> 1.5 </z> </location>
    <location name="VRP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 1.1e6 </ixx>
    <iyy unit="KG*M2"> 8.7e6 </iyy>
    <izz unit="KG*M2"> 9.0e6 </izz>
    <ixy unit="KG*M2"> 0.0 </ixy>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <iyz unit="KG*M2"> 0.0 </iyz>
    <emptywt unit="KG"> 90000.0 </emptywt>
    <location name="CG" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </mass_balance>

  <!-- Nose and main gear, always down (the runs end before touchdown). -->
  <ground_reactions>
    <contact type="BOGEY" name="NOSE">
      <location unit="M"> <x> -11.0 </x> <y> 0.0 </y> <z> -4.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.02 </rolling_friction>
      <spring_coeff unit="N/M"> 2.0e6 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 4.0e5 </damping_coeff>
      <max_steer unit="DEG"> 0.0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="LEFT_MAIN">
      <location unit="M"> <x> 2.0 </x> <y> -3.5 </y> <z> -4.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.02 </rolling_friction>
      <spring_coeff unit="N/M"> 6.0e6 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 1.2e6 </damping_coeff>
      <max_steer unit="DEG"> 0.0 </max_steer>
      <brake_group> LEFT </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="RIGHT_MAIN">
      <location unit="M"> <x> 2.0 </x> <y> 3.5 </y> <z> -4.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.02 </rolling_friction>
      <spring_coeff unit="N/M"> 6.0e6 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 1.2e6 </damping_coeff>
      <max_steer unit="DEG"> 0.0 </max_steer>
      <brake_group> RIGHT </brake_group>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <propulsion/>

  <flight_control name="orbiter-attitude-loop">
    <!-- guidance inputs (written by the Python guidance) -->
    <property value="0.6981317"> fcs/alpha-cmd-rad </property>
    <property value="0.6981317"> fcs/alpha-cmd-initial-rad </property>
    <property value="0.0"> fcs/bank-cmd-rad </property>
    <property value="0.0872664626"> fcs/bank-rate-limit-rad_sec </property>
    <!-- loop gains: pitch wn = 2 rad/s, zeta = 0.8; bank loop 1.5 rad/s; rate loop 6 rad/s -->
    <property value="4.0"> fcs/gain/alpha-kp </property>
    <property value="3.2"> fcs/gain/alpha-kd </property>
    <property value="1.5"> fcs/gain/bank-k </property>
    <property value="2.0"> fcs/gain/beta-k </property>
    <property value="6.0"> fcs/gain/rate-k </property>
    <!-- roll law: 0 shaped, 1 rcs; jet-law parameters (the driver sets them from truth.rcs) -->
    <property value="0"> fcs/attitude-control-mode </property>
    <property value="0.02617994"> fcs/rcs/roll-accel-rad_sec2 </property>
    <property value="0.00872665"> fcs/rcs/attitude-deadband-rad </property>
    <property value="0.00174533"> fcs/rcs/rate-deadband-rad_sec </property>
    <property value="0.04"> fcs/rcs/min-on-time-sec </property>
    <!-- the switching parabola decelerates at this fraction of a (margin for the lag) -->
    <property value="0.8"> fcs/rcs/decel-fraction </property>
    <!-- and is capped by a linear rise, rate gain x (|e| - e_db), near the deadband edge -->
    <property value="1.0"> fcs/rcs/edge-gain-per-sec </property>

    <!-- Command shaping: a real orbiter's roll and pitch accelerations are limited, and
         the flight software ramps its commands. Two first-order lags after the rate
         limiter make the commanded bank and alpha smooth to second order (no step in
         angular acceleration), so the truth has no corner a 1 Hz downlist could not
         represent. Peak reversal roll acceleration is about rate_limit / (e tau). -->
    <channel name="bank command">
      <actuator name="fcs/bank-cmd-limited-rad">
        <input> fcs/bank-cmd-rad </input>
        <rate_limit> fcs/bank-rate-limit-rad_sec </rate_limit>
      </actuator>
      <lag_filter name="fcs/bank-cmd-lag1-rad">
        <input> fcs/bank-cmd-limited-rad </input>
        <c1> 0.4 </c1>
      </lag_filter>
      <lag_filter name="fcs/bank-cmd-shaped-rad">
        <input> fcs/bank-cmd-lag1-rad </input>
        <c1> 0.4 </c1>
      </lag_filter>
    </channel>

    <channel name="alpha command">
      <!-- filtered about the initial command: JSBSim filters start from zero -->
      <summer name="fcs/alpha-cmd-delta-rad">
        <input> fcs/alpha-cmd-rad </input>
        <input> -fcs/alpha-cmd-initial-rad </input>
      </summer>
      <lag_filter name="fcs/alpha-cmd-lag1-rad">
        <input> fcs/alpha-cmd-delta-rad </input>
        <c1> 0.333 </c1>
      </lag_filter>
      <lag_filter name="fcs/alpha-cmd-lag2-rad">
        <input> fcs/alpha-cmd-lag1-rad </input>
        <c1> 0.333 </c1>
      </lag_filter>
      <summer name="fcs/alpha-cmd-shaped-rad">
        <input> fcs/alpha-cmd-lag2-rad </input>
        <input> fcs/alpha-cmd-initial-rad </input>
      </summer>
    </channel>

    <channel name="bank about the velocity">
      <fcs_function name="fcs/mu-sin-cos-gamma">
        <function>
          <sum>
            <product>
              <sin> <property> attitude/theta-rad </property> </sin>
              <cos> <property> aero/alpha-rad </property> </cos>
              <sin> <property> aero/beta-rad </property> </sin>
            </product>
            <product>
              <sin> <property> attitude/phi-rad </property> </sin>
              <cos> <property> attitude/theta-rad </property> </cos>
              <cos> <property> aero/beta-rad </property> </cos>
            </product>
            <product>
              <value> -1.0 </value>
              <sin> <property> aero/alpha-rad </property> </sin>
              <sin> <property> aero/beta-rad </property> </sin>
              <cos> <property> attitude/phi-rad </property> </cos>
              <cos> <property> attitude/theta-rad </property> </cos>
            </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/mu-cos-cos-gamma">
        <function>
          <sum>
            <product>
              <sin> <property> attitude/theta-rad </property> </sin>
              <sin> <property> aero/alpha-rad </property> </sin>
            </product>
            <product>
              <cos> <property> aero/alpha-rad </property> </cos>
              <cos> <property> attitude/phi-rad </property> </cos>
              <cos> <property> attitude/theta-rad </property> </cos>
            </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/mu-rad">
        <function>
          <atan2>
            <property> fcs/mu-sin-cos-gamma </property>
            <property> fcs/mu-cos-cos-gamma </property>
          </atan2>
        </function>
      </fcs_function>
    </channel>

    <!-- Jet-like roll (mode 1). Phase plane of the stability-axis roll: bank error
         e = mu_cmd - mu (raw command), rate ps = p cos(alpha) + r sin(alpha) (Earth-relative
         body rates). Desired rate: 0 inside the attitude deadband, else toward the command
         along the parabola of a constant deceleration k a beyond the deadband, capped at
         the reversal rate and, near the deadband edge, by a linear rise (without it the
         parabola's infinite slope at the edge makes the jets chatter there):
         w_des = sign(e) min(w_max, sqrt(2 k a (|e| - e_db)), K_edge (|e| - e_db)).
         Jets: fire +-a when |w_des - ps| exceeds the rate deadband; once on, stay on until
         the rate error has been removed (sign change) and for at least the minimum on-time.
         The jet state and its on-time are read one frame late by the switch (their own
         previous values): that is the memory of the on/off logic. -->
    <channel name="roll jets">
      <summer name="fcs/rcs/bank-error-rad">
        <input> fcs/bank-cmd-rad </input>
        <input> -fcs/mu-rad </input>
      </summer>
      <fcs_function name="fcs/rcs/roll-rate-stab-rad_sec">
        <function>
          <sum>
            <product>
              <property> velocities/p-rad_sec </property>
              <cos> <property> aero/alpha-rad </property> </cos>
            </product>
            <product>
              <property> velocities/r-rad_sec </property>
              <sin> <property> aero/alpha-rad </property> </sin>
            </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/rcs/rate-desired-rad_sec">
        <function>
          <difference>
            <min>
              <property> fcs/bank-rate-limit-rad_sec </property>
              <sqrt>
                <product>
                  <value> 2.0 </value>
                  <property> fcs/rcs/decel-fraction </property>
                  <property> fcs/rcs/roll-accel-rad_sec2 </property>
                  <max>
                    <value> 0.0 </value>
                    <difference>
                      <property> fcs/rcs/bank-error-rad </property>
                      <property> fcs/rcs/attitude-deadband-rad </property>
                    </difference>
                  </max>
                </product>
              </sqrt>
              <product>
                <property> fcs/rcs/edge-gain-per-sec </property>
                <max>
                  <value> 0.0 </value>
                  <difference>
                    <property> fcs/rcs/bank-error-rad </property>
                    <property> fcs/rcs/attitude-deadband-rad </property>
                  </difference>
                </max>
              </product>
            </min>
            <min>
              <property> fcs/bank-rate-limit-rad_sec </property>
              <sqrt>
                <product>
                  <value> 2.0 </value>
                  <property> fcs/rcs/decel-fraction </property>
                  <property> fcs/rcs/roll-accel-rad_sec2 </property>
                  <max>
                    <value> 0.0 </value>
                    <difference>
                      <value> 0.0 </value>
                      <sum>
                        <property> fcs/rcs/bank-error-rad </property>
                        <property> fcs/rcs/attitude-deadband-rad </property>
                      </sum>
                    </difference>
                  </max>
                </product>
              </sqrt>
              <product>
                <property> fcs/rcs/edge-gain-per-sec </property>
                <max>
                  <value> 0.0 </value>
                  <difference>
                    <value> 0.0 </value>
                    <sum>
                      <property> fcs/rcs/bank-error-rad </property>
                      <property> fcs/rcs/attitude-deadband-rad </property>
                    </sum>
                  </difference>
                </max>
              </product>
            </min>
          </difference>
        </function>
      </fcs_function>
      <summer name="fcs/rcs/rate-error-rad_sec">
        <input> fcs/rcs/rate-desired-rad_sec </input>
        <input> -fcs/rcs/roll-rate-stab-rad_sec </input>
      </summer>
      <fcs_function name="fcs/rcs/rate-deadband-neg-rad_sec">
        <function>
          <product>
            <value> -1.0 </value>
            <property> fcs/rcs/rate-deadband-rad_sec </property>
          </product>
        </function>
      </fcs_function>
      <!-- last frame's jet state (the jet switch below runs after this copy) -->
      <pure_gain name="fcs/rcs/roll-jet-prev">
        <input> fcs/rcs/roll-jet </input>
        <gain> 1.0 </gain>
      </pure_gain>
      <switch name="fcs/rcs/roll-jet">
        <default value="0.0"/>
        <test logic="AND" value="1.0">
          fcs/rcs/roll-jet-prev == 1.0
          <test logic="OR">
            fcs/rcs/rate-error-rad_sec gt 0.0
            fcs/rcs/on-time-sec lt fcs/rcs/min-on-time-sec
          </test>
        </test>
        <test logic="AND" value="-1.0">
          fcs/rcs/roll-jet-prev == -1.0
          <test logic="OR">
            fcs/rcs/rate-error-rad_sec lt 0.0
            fcs/rcs/on-time-sec lt fcs/rcs/min-on-time-sec
          </test>
        </test>
        <test value="1.0">
          fcs/rcs/rate-error-rad_sec gt fcs/rcs/rate-deadband-rad_sec
        </test>
        <test value="-1.0">
          fcs/rcs/rate-error-rad_sec lt fcs/rcs/rate-deadband-neg-rad_sec
        </test>
      </switch>
      <!-- time the jet has fired in its present direction, this frame included -->
      <summer name="fcs/rcs/on-time-next-sec">
        <input> fcs/rcs/on-time-sec </input>
        <input> simulation/dt </input>
      </summer>
      <switch name="fcs/rcs/on-time-sec">
        <default value="simulation/dt"/>
        <test value="0.0">
          fcs/rcs/roll-jet == 0.0
        </test>
        <test value="fcs/rcs/on-time-next-sec">
          fcs/rcs/roll-jet == fcs/rcs/roll-jet-prev
        </test>
      </switch>
      <pure_gain name="fcs/rcs/roll-accel-stab-rad_sec2">
        <input> fcs/rcs/roll-jet </input>
        <gain> fcs/rcs/roll-accel-rad_sec2 </gain>
      </pure_gain>
    </channel>

    <channel name="pitch">
      <fcs_function name="fcs/pitch-accel-cmd-rad_sec2">
        <function>
          <difference>
            <product>
              <property> fcs/gain/alpha-kp </property>
              <difference>
                <property> fcs/alpha-cmd-shaped-rad </property>
                <property> aero/alpha-rad </property>
              </difference>
            </product>
            <product>
              <property> fcs/gain/alpha-kd </property>
              <property> aero/alphadot-rad_sec </property>
            </product>
          </difference>
        </function>
      </fcs_function>
      <!-- M = Iyy qdot_cmd + (Ixx - Izz) p r   (cancels the gyroscopic term) -->
      <fcs_function name="fcs/pitch-moment-ftlb">
        <function>
          <sum>
            <product>
              <property> inertia/iyy-slugs_ft2 </property>
              <property> fcs/pitch-accel-cmd-rad_sec2 </property>
            </product>
            <product>
              <difference>
                <property> inertia/ixx-slugs_ft2 </property>
                <property> inertia/izz-slugs_ft2 </property>
              </difference>
              <property> velocities/pi-rad_sec </property>
              <property> velocities/ri-rad_sec </property>
            </product>
          </sum>
        </function>
      </fcs_function>
    </channel>

    <channel name="lateral">
      <fcs_function name="fcs/roll-rate-stab-cmd-rad_sec">
        <function>
          <product>
            <property> fcs/gain/bank-k </property>
            <difference>
              <property> fcs/bank-cmd-shaped-rad </property>
              <property> fcs/mu-rad </property>
            </difference>
          </product>
        </function>
        <clipto> <min> -0.15 </min> <max> 0.15 </max> </clipto>
      </fcs_function>
      <fcs_function name="fcs/yaw-rate-stab-cmd-rad_sec">
        <function>
          <product>
            <property> fcs/gain/beta-k </property>
            <property> aero/beta-rad </property>
          </product>
        </function>
      </fcs_function>
      <fcs_function name="fcs/p-cmd-rad_sec">
        <function>
          <difference>
            <product>
              <property> fcs/roll-rate-stab-cmd-rad_sec </property>
              <cos> <property> aero/alpha-rad </property> </cos>
            </product>
            <product>
              <property> fcs/yaw-rate-stab-cmd-rad_sec </property>
              <sin> <property> aero/alpha-rad </property> </sin>
            </product>
          </difference>
        </function>
      </fcs_function>
      <fcs_function name="fcs/r-cmd-rad_sec">
        <function>
          <sum>
            <product>
              <property> fcs/roll-rate-stab-cmd-rad_sec </property>
              <sin> <property> aero/alpha-rad </property> </sin>
            </product>
            <product>
              <property> fcs/yaw-rate-stab-cmd-rad_sec </property>
              <cos> <property> aero/alpha-rad </property> </cos>
            </product>
          </sum>
        </function>
      </fcs_function>
      <!-- shaped: L = Ixx Krate (p_cmd - p) + (Izz - Iyy) q r -->
      <fcs_function name="fcs/roll-moment-shaped-ftlb">
        <function>
          <sum>
            <product>
              <property> inertia/ixx-slugs_ft2 </property>
              <property> fcs/gain/rate-k </property>
              <difference>
                <property> fcs/p-cmd-rad_sec </property>
                <property> velocities/p-rad_sec </property>
              </difference>
            </product>
            <product>
              <difference>
                <property> inertia/izz-slugs_ft2 </property>
                <property> inertia/iyy-slugs_ft2 </property>
              </difference>
              <property> velocities/qi-rad_sec </property>
              <property> velocities/ri-rad_sec </property>
            </product>
          </sum>
        </function>
      </fcs_function>
      <!-- shaped: N = Izz Krate (r_cmd - r) + (Iyy - Ixx) p q -->
      <fcs_function name="fcs/yaw-moment-shaped-ftlb">
        <function>
          <sum>
            <product>
              <property> inertia/izz-slugs_ft2 </property>
              <property> fcs/gain/rate-k </property>
              <difference>
                <property> fcs/r-cmd-rad_sec </property>
                <property> velocities/r-rad_sec </property>
              </difference>
            </product>
            <product>
              <difference>
                <property> inertia/iyy-slugs_ft2 </property>
                <property> inertia/ixx-slugs_ft2 </property>
              </difference>
              <property> velocities/pi-rad_sec </property>
              <property> velocities/qi-rad_sec </property>
            </product>
          </sum>
        </function>
      </fcs_function>
      <!-- rcs: stability-axis roll acceleration from the jets, stability-axis yaw
           rs' = Krate (Kbeta beta - rs), rs = -p sin(alpha) + r cos(alpha); in body axes
           p' = ps' cos(alpha) - rs' sin(alpha), r' = ps' sin(alpha) + rs' cos(alpha) -->
      <fcs_function name="fcs/rcs/yaw-accel-stab-rad_sec2">
        <function>
          <product>
            <property> fcs/gain/rate-k </property>
            <difference>
              <property> fcs/yaw-rate-stab-cmd-rad_sec </property>
              <sum>
                <product>
                  <value> -1.0 </value>
                  <property> velocities/p-rad_sec </property>
                  <sin> <property> aero/alpha-rad </property> </sin>
                </product>
                <product>
                  <property> velocities/r-rad_sec </property>
                  <cos> <property> aero/alpha-rad </property> </cos>
                </product>
              </sum>
            </difference>
          </product>
        </function>
      </fcs_function>
      <fcs_function name="fcs/rcs/roll-moment-ftlb">
        <function>
          <sum>
            <product>
              <property> inertia/ixx-slugs_ft2 </property>
              <difference>
                <product>
                  <property> fcs/rcs/roll-accel-stab-rad_sec2 </property>
                  <cos> <property> aero/alpha-rad </property> </cos>
                </product>
                <product>
                  <property> fcs/rcs/yaw-accel-stab-rad_sec2 </property>
                  <sin> <property> aero/alpha-rad </property> </sin>
                </product>
              </difference>
            </product>
            <product>
              <difference>
                <property> inertia/izz-slugs_ft2 </property>
                <property> inertia/iyy-slugs_ft2 </property>
              </difference>
              <property> velocities/qi-rad_sec </property>
              <property> velocities/ri-rad_sec </property>
            </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/rcs/yaw-moment-ftlb">
        <function>
          <sum>
            <product>
              <property> inertia/izz-slugs_ft2 </property>
              <sum>
                <product>
                  <property> fcs/rcs/roll-accel-stab-rad_sec2 </property>
                  <sin> <property> aero/alpha-rad </property> </sin>
                </product>
                <product>
                  <property> fcs/rcs/yaw-accel-stab-rad_sec2 </property>
                  <cos> <property> aero/alpha-rad </property> </cos>
                </product>
              </sum>
            </product>
            <product>
              <difference>
                <property> inertia/iyy-slugs_ft2 </property>
                <property> inertia/ixx-slugs_ft2 </property>
              </difference>
              <property> velocities/pi-rad_sec </property>
              <property> velocities/qi-rad_sec </property>
            </product>
          </sum>
        </function>
      </fcs_function>
      <switch name="fcs/roll-moment-ftlb">
        <default value="fcs/roll-moment-shaped-ftlb"/>
        <test value="fcs/rcs/roll-moment-ftlb"> fcs/attitude-control-mode == 1 </test>
      </switch>
      <switch name="fcs/yaw-moment-ftlb">
        <default value="fcs/yaw-moment-shaped-ftlb"/>
        <test value="fcs/rcs/yaw-moment-ftlb"> fcs/attitude-control-mode == 1 </test>
      </switch>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- The coefficients, named so that the truth records them (aero/coefficient/*) and
         estimator.aero_database reads them; the axes below apply them. JSBSim evaluates
         these functions first, with the alpha, Mach and qbar of this frame. -->
    <function name="aero/coefficient/CD">
      <description>Drag coefficient CD(alpha deg, Mach)</description>
      <table>
        <independentVar lookup="row"> aero/alpha-deg </independentVar>
        <independentVar lookup="column"> velocities/mach </independentVar>
        <tableData>
                0.3      0.8      1.2      2.0      3.0      5.0     10.0     20.0     30.0
       -10.0   0.1107   0.1107   0.1582   0.1266   0.0966   0.0941   0.0941   0.0941   0.0941
         0.0   0.0350   0.0350   0.1041   0.0909   0.0733   0.0800   0.0800   0.0800   0.0800
         5.0   0.0539   0.0539   0.1170   0.0987   0.0776   0.0818   0.0818   0.0818   0.0818
        10.0   0.1107   0.1107   0.1582   0.1266   0.0966   0.0941   0.0941   0.0941   0.0941
        15.0   0.2054   0.2054   0.2312   0.1810   0.1386   0.1268   0.1268   0.1268   0.1268
        20.0   0.3345   0.3345   0.3366   0.2660   0.2100   0.1880   0.1880   0.1880   0.1880
        25.0   0.4702   0.4702   0.4583   0.3757   0.3118   0.2838   0.2838   0.2838   0.2838
        30.0   0.6061   0.6061   0.5934   0.5102   0.4458   0.4175   0.4175   0.4175   0.4175
        35.0   0.7422   0.7422   0.7421   0.6696   0.6124   0.5895   0.5895   0.5895   0.5895
        40.0   0.8786   0.8786   0.9034   0.8523   0.8093   0.7971   0.7971   0.7971   0.7971
        45.0   1.0152   1.0152   1.0753   1.0545   1.0317   1.0346   1.0346   1.0346   1.0346
        50.0   1.1520   1.1520   1.2549   1.2708   1.2725   1.2937   1.2937   1.2937   1.2937
        60.0   1.4263   1.4263   1.6222   1.7178   1.7726   1.8337   1.8337   1.8337   1.8337
        </tableData>
      </table>
    </function>

    <function name="aero/coefficient/CL">
      <description>Lift coefficient CL(alpha deg, Mach)</description>
      <table>
        <independentVar lookup="row"> aero/alpha-deg </independentVar>
        <independentVar lookup="column"> velocities/mach </independentVar>
        <tableData>
                0.3      0.8      1.2      2.0      3.0      5.0     10.0     20.0     30.0
       -10.0  -0.5200  -0.5200  -0.3640  -0.2303  -0.1411  -0.0742  -0.0742  -0.0742  -0.0742
         0.0   0.0000   0.0000   0.0000   0.0000   0.0000   0.0000   0.0000   0.0000   0.0000
         5.0   0.2600   0.2600   0.1756   0.1033   0.0551   0.0189   0.0189   0.0189   0.0189
        10.0   0.5200   0.5200   0.3640   0.2303   0.1411   0.0742   0.0742   0.0742   0.0742
        15.0   0.7800   0.7800   0.5636   0.3781   0.2545   0.1618   0.1618   0.1618   0.1618
        20.0   0.9440   0.9440   0.7098   0.5090   0.3752   0.2748   0.2748   0.2748   0.2748
        25.0   0.9640   0.9640   0.7682   0.6004   0.4886   0.4047   0.4047   0.4047   0.4047
        30.0   0.9840   0.9840   0.8290   0.6962   0.6077   0.5413   0.5413   0.5413   0.5413
        35.0   1.0040   1.0040   0.8884   0.7893   0.7233   0.6737   0.6737   0.6737   0.6737
        40.0   1.0240   1.0240   0.9425   0.8727   0.8262   0.7913   0.7913   0.7913   0.7913
        45.0   1.0440   1.0440   0.9880   0.9399   0.9079   0.8839   0.8839   0.8839   0.8839
        50.0   1.0640   1.0640   1.0217   0.9854   0.9612   0.9430   0.9430   0.9430   0.9430
        60.0   1.1040   1.1040   1.0457   0.9958   0.9625   0.9375   0.9375   0.9375   0.9375
        </tableData>
      </table>
    </function>

    <function name="aero/coefficient/CY">
      <description>Side-force coefficient CYbeta beta, CYbeta = -0.9 /rad</description>
      <product>
        <property> aero/beta-rad </property>
        <value> -0.9 </value>
      </product>
    </function>

    <axis name="DRAG">
      <function name="aero/force/drag">
        <description>Drag: qbar S CD</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CD </property>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description>Side force: qbar S CY</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CY </property>
        </product>
      </function>
    </axis>

    <axis name="LIFT">
      <function name="aero/force/lift">
        <description>Lift: qbar S CL</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CL </property>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll-control">
        <description>Idealized roll control moment from the FCS</description>
        <property> fcs/roll-moment-ftlb </property>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch-control">
        <description>Idealized pitch control moment from the FCS</description>
        <property> fcs/pitch-moment-ftlb </property>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw-control">
        <description>Idealized yaw control moment from the FCS</description>
        <property> fcs/yaw-moment-ftlb </property>
      </function>
    </axis>
  </aerodynamics>

</fdm_config>
