# The arm of shared/design/arm-model.md, exactly as armrepro.arm.ArmParams defines it: every key
# null = keep the default. To plug in another arm, copy this file to conf/arm/<name>.yaml, set the
# values that differ (SI units, radians) and select it with `arm=<name>`. Muscle order everywhere:
# anterior deltoid, posterior deltoid, brachialis, triceps short head, biceps, triceps long head.
body_mass: null          # kg (paper: 80)
height: null             # m (paper: 1.77); segment lengths/masses/inertias follow Winter's ratios
endpoint_from_elbow: null  # m, elbow -> hand point that must enter the target (0.330)
f_max: null              # N per muscle at strength 1, e.g. [681.55, 681.55, 583.76, 1555.28, 849.29, 777.64]
l_opt: null              # m per muscle
moment_arms: null        # m per muscle, [shoulder, elbow], e.g. [[0.04, 0.0], [-0.04, 0.0], ...]
q_opt: null              # rad, posture where every fibre is at optimal length
t_act: null              # s, activation time constant (0.010)
t_deact: null            # s, deactivation time constant (0.040)
fl_width: null
fv_a_hill: null
fv_g_max: null
vmax_per_lopt: null      # 1/s
pee_slack: null
pee_stiffness: null
pee_cap: null
q_min: null              # rad, joint stops
q_max: null
