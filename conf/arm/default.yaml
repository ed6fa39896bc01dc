# The paper's arm as rebuilt in docs/model.md: every value is armrepro.arm.ArmParams' own default, so
# this file changes nothing. `python -m armrepro.arm [overrides]` prints the resolved values as tables
# (derived ones and the strength included); `python -m armrepro --cfg job` shows the key `arm`.
# To plug in another arm, create conf/arm/<name>.yaml with only the keys that differ (SI units,
# radians; lists replace the default whole) and select it with `arm=<name>`, e.g.
#   t_act: 0.02                                      # s
#   f_max: [681.55, 681.55, 583.76, 1555.28, 849.29, 777.64]   # N per muscle at strength 1
# Muscle order of every per-muscle list: anterior deltoid, posterior deltoid, brachialis,
# triceps short head, biceps, triceps long head (AD, PD, BRA, TRIsh, BIC, TRIl); moment_arms
# rows are [shoulder, elbow] in m. `strength` is not an arm key: it is the top-level `strength`.
{}
