# What one policy update (REPS, paper Eqs. 4-6, with the coordination-matrix update) reports
# (drdmp_core.Learner.tell, with drdmp_core.LearningSession's `rejected`).

uint32 update                 # updates done so far, this one included
float64 reward_mean           # 1: mean return of the update's rollouts
float64 reward_std            # 1: standard deviation of those returns
uint32 latent_dim             # r: latent dimension after the update
float64 eta                   # 1: REPS temperature found by the dual (NaN when not applicable)
uint32 rollouts_used          # rollouts used by all updates so far
float64 omega_overlap         # 1: overlap of the new and old Omega subspaces (NaN when none)
uint32 omega_updates_truncated  # Omega updates the overlap safeguard truncated so far
uint32 redrawn                # samples of this update the feasibility check drew again
uint32 rejected               # executions of this update the executor rejected (replaced
                              # samples and rollouts recorded with reject_penalty)
