# The virtual cohort's population (hvroc cohort, hvroc power): ASSUMPTIONS, not measurements.
# Each participant's 12 identified LQS parameters are drawn independently, log-normally around the
# paper's subject: parameter = median * exp(spread * z), z ~ N(0, 1), so `spread` is the standard
# deviation of ln(parameter) across people (0.3 is about x/÷ 1.35 for one standard deviation).
# Nobody has measured how LQS parameters vary across a population: the values below only say that
# people differ by tens of percent in how they weigh accuracy, speed and effort, and a little more
# in their motor and sensory noise. Replace them once a real study has identified several people.
median: subject_paper.yaml    # the paper's subject (relative to this file)
spread:
  Q_N[v]: 0.3                 # terminal weight on velocity
  Q_N[f]: 0.3                 # terminal weight on force
  R: 0.3                      # effort weight
  sigma_1: 0.25               # process noise on p
  sigma_2: 0.25               # process noise on v
  sigma_3: 0.25               # process noise on f
  sigma_4: 0.25               # process noise on g
  sigma_5: 0.25               # sensory noise on p
  sigma_6: 0.25               # sensory noise on v
  sigma_7: 0.25               # sensory noise on f
  sigma_8: 0.2                # control-dependent noise
  sigma_9: 0.2                # state-dependent noise
# How each virtual participant is identified and synthesised. The identification here is cheaper
# than `hvroc identify` (fewer alternations, start points and scoring iterations) and the
# synthesis uses a smaller differential evolution (popsize 6, 25 generations instead of 10 and
# 60); docs/science.md, "Cohort and power", says what that costs.
procedure:
  identification: {max_outer: 2, global_points: 8, local_iterations: 4}
  synthesis: {popsize: 6, maxiter: 25}
