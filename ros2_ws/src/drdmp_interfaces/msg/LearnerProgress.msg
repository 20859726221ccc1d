# The learner after every recorded rollout, every replaced sample and at the end
# (learner -> anyone, ~/progress). (Conversions: drdmp_ros._wire.progress_to_msg /
# msg_to_progress.)

uint8 KIND_ROLLOUT = 0   # a rollout was recorded: every field below is set
uint8 KIND_REPLACED = 1  # the executor rejected a sample, a new one is executed instead:
                         # rollout_id, update, reason, replaced and attempt are set
uint8 KIND_FINISHED = 2  # the last message of a run: only update is set

string session_id
uint8 kind              # KIND_*
uint32 update           # updates done so far
string rollout_id       # the rollout ('' when finished)
uint32 attempt          # the execution attempt of the new sample (KIND_REPLACED; else 0)
string status           # "done" or "rejected" (RolloutResult.STATUS_*; '' unless a rollout)
string reason           # why it was rejected ('' otherwise)
float64 rollout_return  # 1: the rollout's return, sum of r_t
float64[] r_t           # (Nt,) per-step rewards of Eq. 29
uint32 received         # rollouts of the current update recorded so far
uint32 rollouts         # K: rollouts per update
uint32 latent_dim       # r: the current latent dimension
float64 r_color         # 1: vision terms used (NaN when rejected)
float64 r_depth         # 1
float64 r_acc           # sum of the acceleration costs acc_t (NaN when rejected)
float64 time_scale      # 1: slow-down applied by the executor (NaN when rejected)
bool valid              # the vision terms' validity (false when rejected)
string message          # the vision node's message
uint32 redrawn          # times the feasibility check drew this rollout's sample again
uint32 replaced         # times the executor rejected it and a new sample replaced it

bool updated            # this rollout completed an update: update_info and policy_mean are set
UpdateInfo update_info
float64[] policy_mean   # (n,) mu_w after the update (empty unless updated)
