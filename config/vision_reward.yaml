# Vision reward of the folding task (Eqs. 29-30), read by drdmp_core._vision.load_vision_params.
# Keys left out keep the defaults of VisionParams (which equal the values below).
# See docs/vision_reward.md for the method and the units.
vision_reward:
  # --- segmentation of the blue garment (OpenCV HSV: H 0-179, S 0-255, V 0-255) ---
  # The simulated garment is RGB (30, 60, 200): H = 115, S = 217, V = 200 before shading; the
  # shading (ambient 0.35) keeps H and S and lowers V to >= 70. Real polo blues: H 100-130.
  hsv_lower: [100, 80, 40]
  hsv_upper: [130, 255, 255]
  open_ksize: 3          # elliptic kernel of the opening (removes specks); 0 = skip
  close_ksize: 5         # elliptic kernel of the closing (fills small holes); 0 = skip
  largest_blob: true     # keep the largest connected component (false: all >= min_blob_pixels)
  min_blob_pixels: 150   # fewer garment pixels: "no garment in view" (~0.005 m^2 at 1.5 m, 320x240)
  # --- R_color (Eq. 30) ---
  # The garment is 0.5 m wide x 0.7 m long (config/cloth.yaml). The fold brings the grasped short
  # edge (the shoulders) onto the opposite one: the length halves and the width stays, so the
  # folded garment's bounding rectangle is 0.5 x 0.35 m.
  a_ref: 0.50            # m, longer side
  b_ref: 0.35            # m, shorter side
  color_scale: 100.0     # 1/m^2: a 5 cm error on one side of a rectangular result costs 0.25
  # --- R_depth (wrinkles) ---
  depth_scale: 1.0       # R_depth = depth_scale * mean slope (dimensionless, m/m)
  erode_px: 3            # garment mask erosion before averaging (the boundary jump never counts)
  smooth_sigma_px: 2.0   # Gaussian smoothing of the garment depth (px); Kinect noise at 1.5 m
                         # alone gives a mean slope ~0.04 with it, ~0.37 without
  max_slope: 5.0         # per-pixel cap of tan(theta) (near-vertical folds)
  min_depth: 0.3         # m; valid depth in [min_depth, max_depth)
  max_depth: 4.0         # m; >= max_depth is treated as saturated / no return
  min_valid_fraction: 0.5
  # --- unusable images ---
  penalty_max: 10.0      # R_color = R_depth = penalty_max, valid = false; also caps both terms
