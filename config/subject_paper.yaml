# The subject identified in the study paper (Kille, Varga, Hohmann, "Study on Human-Variability-
# Respecting Optimal Control Affecting Human Interaction Experience", section "Numerical example").
# The identified values only mean something together with the grid (dt, horizon) and the reach they
# were identified on; the paper does not state dt and N, the project assumes 0.01 s and 100 samples
# (docs/science.md, 'The human model (LQS)').
dt: 0.01            # s, sample time
horizon: 100        # state samples of one reach (N)
reach: 0.24         # m, p_ref of the modelled reach: -0.12 m -> +0.12 m
plant:
  mass: 50.0        # kg
  damping: 75.0     # kg/s
  tau1: 0.04        # s, activation filter (g)
  tau2: 0.04        # s, force filter (f)
cost:
  R: 3.43e-9        # effort weight R_H on u_H
  # Terminal weights on [p - p_ref, v, f, g, p_ref] (error coordinates; position weight fixed to 1).
  Q_N: [1.0, 0.253, 34.2, 0.0, 0.0]
noise:
  # sigma_1..4: process std on p [m], v [m/s], f [N], g; sigma_5..7: sensory std on p, v, f;
  # sigma_8: control-dependent (C = sigma_8 B_H); sigma_9: state-dependent (D_j = sigma_9 e_j e_j' H_H).
  sigma: [1.8e-3, 1.10e-5, 1.63e-2, 1.68e-2, 1.61e-2, 4.12e-2, 1.53e-2, 1.25, 1.4e-3]
