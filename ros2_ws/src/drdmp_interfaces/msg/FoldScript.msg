# The scripted folding demonstration the learner learns from (drdmp_core.tasks.FoldScript; the
# fold_script: section of a demonstration YAML, e.g. config/demo_fold.yaml). Positions are of
# the left gripper in the world frame; the right one mirrors it in y.

float64 y_half          # m: half the distance between the grippers (their y is +-y_half)
float64[3] start        # m: (x, y, z) at the start (the arms' start configuration)
float64[3] laid         # m: (x, y, z) where the garment is laid on the table
float64[3] fold         # m: (x, y, z) at the end of the fold
float64 t_laid          # s: time the garment is laid
float64 t_fold          # s: time the fold ends
float64 lag             # s: delay of the right arm (a deliberate fault)
float64 carry_short     # m: how much shorter the right arm's forward carry is (a fault)
float64 end_height      # m: height of the grippers above the table at the end
float64 end_yaw         # rad: rotation of both grippers about the vertical at the end
