# HVROC synthesis settings per variant (docs/science.md, "HVROC synthesis"; paper "Automation").
# s = [s_highMidVar, s_lowMidVar, s_endVar, s_ref]; only one of the first two may be non-zero.
# rho_end is the target endpoint-variance ratio to human-only: 0 is the literal reading of the
# flattened Proposition 1 excerpt, 1 keeps the endpoint variance as the human's.
# The weights below were chosen (docs/science.md, "HVROC synthesis") so that on the paper's subject all four
# findings of the paper's Discussion hold; "low" weighs its mid-movement term 0.3 and its endpoint
# term 3: with (0, 1, 1, 0.5) the optimiser cuts the endpoint variance to 0.6 of human-only.
common:
  s_eff: 0.01                  # weight of sum E[u_A^2] / sum E[u_H^2] (0 = the paper's objective)
  rho_end: 1.0
  # Box on log10 [q_p, q_v, q_pN, q_vN] (r_A = 1). A wider box, [-10, 30], is possible; above ~1e14
  # the Riccati recursion loses the running weights in round-off (S / Q > 1e16) and the optimiser
  # exploits the noise (docs/science.md, "HVROC synthesis").
  bounds_log10: [-6.0, 14.0]
  aware: false                 # plan the LQR on A (false) or on A - B_H L_H (true)
  measurement_std: [1.0e-4, 1.0e-3]  # m, m/s: the automation's p, v measurement noise
  # Differential evolution's population multiplier: 6 x 4 weights per generation. Larger
  # populations found the same optimum (to about 1e-6 of the objective, relatively) on the
  # paper's subject and on subjects around it, in more of the participant's time.
  popsize: 6
  maxiter: 60                  # generations at most
  # The search ends once its population's objectives agree to this, relatively, and the local
  # polish refines the best point: the last generations before a tighter spread only move the
  # weights that barely change the objective, at the participant's expense.
  tol: 1.0e-4
  seed: 1
  workers: 1                   # processes for the population (1 = serial)
high:
  s: [1.0, 0.0, 1.0, 0.5]
low:
  s: [0.0, 0.3, 3.0, 0.5]
