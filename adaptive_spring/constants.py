"""Physical and numerical constants of the stand, in SI units and radians.

Where each value comes from is in ``models/README.md``. Everything that an
experiment may change at run time (mass, spring, timestep) has its default here.
"""

THIGH_LENGTH = 0.28  # m, hip pitch axis to knee axis (paper, Sec. III-A)
SHIN_LENGTH = 0.28  # m, knee axis to foot centre (paper)
HIP_FOOT_OFFSET = 0.105  # m, hip-to-foot distance at slider height h = 0 (authors' logs)
CAD_KNEE_BEND = 2.73  # rad, knee bend from straight at the authors' alpha = 0 (authors' logs)

KP = 300.0  # N*m/rad, PD proportional gain (paper)
KV = 1.0  # N*m*s/rad, PD derivative gain (paper)

UPPER_BODY_MASS = 4.1  # kg, default upper-body mass m (paper, Table 1)
LEG_MASS = 1.3  # kg, hip housing + thigh + shin + foot (implied by the authors' torques)
GRAVITY = 9.81  # m/s^2

K_JOULE = 2.2  # Joule-model constant K in E = K * sum(tau^2) * dt (authors' code)

CONTROL_RATE = 100.0  # Hz, reference update and logging rate (paper)
TIMESTEP = 0.001  # s, default physics timestep
INTEGRATOR = "implicitfast"  # default MuJoCo integrator
DURATION = 10.0  # s, logged duration (paper: 10 s = 1000 samples)
WARMUP_MIN = 5.0  # s, minimum warm-up; rounded up to whole periods. The PD-held stand rings
# at about 3.8 Hz with ~4 % damping (time constant ~1 s): 5 s leaves < 1 % of the transient.

JOINTS = ("hip_roll", "hip_pitch", "knee")  # actuated joints, in actuator order
