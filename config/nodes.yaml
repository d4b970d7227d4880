# ROS 2 parameters of the vehicle bring-up (ros__parameters form, loaded with
# --params-file by `regen-suspension up`, the console scripts and launch/vehicle.launch.py).
# Every parameter is declared with a descriptor (units, range) by its node; see
# `regen-suspension param describe NODE NAME`. Values not from the thesis are marked "# assumed".
/**:
  ros__parameters:
    use_sim_time: true                  # /road_vehicle publishes /clock (lockstep sim time)

/**/corner_controller:
  ros__parameters:
    calibration: prototype              # prototype (measured losses, §6.1) or design (CFD model)
    fidelity: fast                      # fast (averaged current loop) or detailed (40 kHz FOC)
    damping.mode: constant_ceq          # Algorithm 2: i_q,ref = c_eq * Omega[rpm]
    damping.ceq: 6.0                    # [mA/rpm]  best harvest/comfort of the prototype c_eq sweep (docs/sweeps.md)
    damping.coefficient: 1500.0         # [N*s/m] linear law; floor of skyhook/groundhook  # assumed
    damping.shunt_resistance: 0.14      # [ohm] near the Fig. 2.14 optimum
    damping.skyhook_gain: 2000.0        # [N*s/m]  # assumed
    damping.groundhook_gain: 2000.0     # [N*s/m]  # assumed
    enable_on_start: true               # ENABLE (S1 -> S2) at start, as the road test did
    dissipative_load: false             # load relay, set by the axle ECU when the battery is full (§2.1.2)
    fault_schedule: ""                  # e.g. "rr:overcurrent@2.0+0.5" (`up --inject`)
    state_rate_hz: 100.0                # [Hz] CornerState
    diagnostics_rate_hz: 1.0            # [Hz]

/**/axle_ecu:
  ros__parameters:
    power_rate_hz: 50.0                 # [Hz] AxlePower
    diagnostics_rate_hz: 1.0            # [Hz]
    state_timeout: 0.5                  # [s sim] channel reported lost without CornerState
    forward_timeout: 3.0                # [s wall] a corner answers a forwarded change or command within this

/road_vehicle:
  ros__parameters:
    vehicle_config: vehicle             # config/vehicle.yaml
    road.class: C                       # ISO 8608 (Table 2.1)
    road.seed: 1                        # assumed
    speed_kmh: 50.0                     # [km/h]  # assumed (demo default)
    dt: 0.002                           # [s] 500 Hz, as config/vehicle.yaml dt_s
    duration: 60.0                      # [s sim]
    pace: 0.0                           # real-time factor; 0 = as fast as possible
    deadline: 0.5                       # [s wall] per step before fail-safe substitution  # assumed
    startup_timeout: 30.0               # [s wall] to wait for the four corners
    startup_subscribers: 1              # per excitation topic before step 0 (`up --bag` sets 2 when its logger subscribes to them)
    startup_battery_subscribers: 0      # on /vehicle/battery before step 0 (`up` sets 3: ECUs + its monitor; 4 with a --bag that records it)
    recorder_window: 0.0                # [s sim] ahead of the bag logger's recorded /clock (`up --bag` sets 0.1)
    recorder_timeout: 10.0              # [s wall] without logger progress, then it is no longer waited for
    clock_record: false                 # /clock to the bag logger in ClockRecords (`up --bag` sets true)
    lockstep_record: false              # ... with the excitations and replies (`up --bag` sets true)
    failsafe.calibration: prototype     # corner model (bridge off) for fail-safe loss damping
    dissipative_on_full: true           # §2.1.2: full battery -> DC power to the dissipative load
    state_rate_hz: 100.0                # [Hz] /vehicle/state
    battery_rate_hz: 10.0               # [Hz] /vehicle/battery
    diagnostics_rate_hz: 1.0            # [Hz]
    summary_path: ""                    # run summary JSON (set by `regen-suspension up`)
    exit_on_complete: true              # end the process after the run (summary first)
    battery.capacity_ah: 10.0           # [A*h]  # assumed
    battery.initial_soc: 0.6            # assumed
    battery.full_soc: 0.98              # assumed
    battery.resume_soc: 0.95            # assumed
    battery.nominal_voltage: 48.0       # [V] 48 V bus (§2.1.2)
    battery.internal_resistance: 0.05   # [ohm]  # assumed
    battery.auxiliary_load: 0.0         # [W]  # assumed

/bag_logger:
  ros__parameters:
    use_sim_time: false                 # records on wall time (as `ros2 bag record`); its discovery
                                        # timer must run before sim time starts
    # A smaller bag (`up --bag` reads these too; docs/bags.md, "A bag of a few topics"):
    # topics: [/vehicle/state, /faults]  # record only these (default: every topic)
    # exclude: [/fl/state]               # never these
