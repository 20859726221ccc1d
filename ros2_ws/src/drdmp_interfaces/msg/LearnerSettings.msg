# The settings that define a learning session (learner -> anyone, ~/settings, latched):
# what `drdmp learn --from-bag` rebuilds the session from. See the paper's Table II.
# (Conversions: drdmp_ros._wire.settings_to_msg / msg_to_settings.)

string session_id       # the session's id (drdmp_core.LearningSession.session_id)
string task             # the task's name, e.g. "cloth"
string method           # dmp | fixed | cmu | idr | em | pdr
uint32 r                # latent dimension for fixed / cmu / em (0 = none)
uint32 ns               # N_s: number of coordination matrices (> 1: MCMU)
uint32 mf               # M_f: pDR-DMP parameter dimension (0 = none)
float64 eta             # 1: IDR threshold on sigma_1 / sigma_r (> 1)
float64 epsilon         # 1: REPS KL bound (> 0)
uint32 rollouts         # K: rollouts per update (>= 2)
uint32 reuse            # previous updates whose rollouts are reused (>= 0)
uint32 n_basis          # N_f: basis functions per degree of freedom
int64 seed              # seed of the learner's sampling
float64 reject_penalty  # 1: cost of a rollout the executor rejected (per rollout)
uint32 update           # updates done when these settings were published
FoldScript fold_script  # the demonstration learned from (the learner's `demonstration`)
