# A lab's swarm in Crazyswarm2's format (crazyflie/config/crazyflies.yaml), as SwarmTouch reads it:
#   swarmtouch run --config paper_lab.toml --crazyflies crazyflies.yaml [--sim]
# or, in the config:  [drones]  crazyflies_yaml = "crazyflies.yaml"
# The enabled robots fly, in file order, as the formation's drones 1..N, named as given; each flies
# the motion-capture rigid body of its name. Keys SwarmTouch does not use (firmware_logging,
# broadcasts, motion_capture's marker and dynamics, big_quad, role) are accepted and left alone.
robots:
  cf1:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E701
    initial_position: [-1.2, -1.0, 0.0]   # checked against the motion capture at preflight (0.3 m)
    type: cf21
  cf2:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E702
    initial_position: [-0.6, -1.0, 0.0]
    type: cf21
  cf3:
    enabled: false                         # in for repair: not flown
    uri: radio://0/80/2M/E7E7E7E703
    initial_position: [0.0, -1.0, 0.0]
    type: cf21
  cf4:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E704
    initial_position: [0.6, -1.0, 0.0]
    type: cf21
  cf5:
    enabled: true
    uri: radio://0/90/2M/E7E7E7E705
    initial_position: [1.2, -1.0, 0.0]
    type: cf21bl
robot_types:
  cf21:                                    # Crazyflie 2.1, brushed: arms itself at boot
    motion_capture:
      enabled: true
      marker: default_single_marker
      dynamics: default
    big_quad: false
    battery:
      voltage_warning: 3.8                 # V, at rest: preflight refuses a drone below it
      voltage_critical: 3.7                # V, at rest: in flight (less the load sag) it lands
  cf21bl:                                  # Crazyflie 2.1 Brushless
    motion_capture:
      enabled: true
      marker: default_single_marker
      dynamics: default
    big_quad: false
    battery:
      voltage_warning: 3.8
      voltage_critical: 3.7
    arming_required: true                  # SwarmTouch's key: its firmware needs the arming request
    firmware_params:
      posCtlPid:
        thrustBase: 36000
all:
  firmware_logging:
    enabled: false
  firmware_params:                         # every type's defaults, written at preflight and read back
    commander:
      enHighLevel: 1
    stabilizer:
      estimator: 2                         # 1: complementary, 2: kalman
      controller: 1                        # 1: PID, 2: mellinger
    locSrv:
      extPosStdDev: 1e-3                   # PyYAML reads this as a string; SwarmTouch as 0.001
      extQuatStdDev: 0.5e-1
  broadcasts:
    num_repeats: 15
    delay_between_repeats_ms: 1
