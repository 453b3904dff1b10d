"""Gain tuning through the whole rollout (``jaxquad tune``): the config, the tuning space, the
problem (training batch and objective), the hybrid tuner (CMA-ES with guarded gradient steps),
the gradient tuner, the min-max mode, the gradient-free baselines, other gradient estimators
and the held-out report.

    from jaxquad import tune
    result = tune.run(tune.load_tune_config("tuning/robust.toml"), "out/tune_robust")
    result.gains["gradient"], result.report["held_out"]
"""

from jaxquad.tune.config import AdversarialModel as AdversarialModel
from jaxquad.tune.config import TuneConfig as TuneConfig
from jaxquad.tune.config import load_tune_config as load_tune_config
from jaxquad.tune.pipeline import Result as Result
from jaxquad.tune.pipeline import run as run
from jaxquad.tune.problem import Problem as Problem
from jaxquad.tune.problem import make_problem as make_problem
from jaxquad.tune.report import ecdf as ecdf
from jaxquad.tune.report import failure_line as failure_line
from jaxquad.tune.report import hybrid_curve as hybrid_curve
from jaxquad.tune.report import learning_curve as learning_curve
from jaxquad.tune.report import objective_vs_rollouts as objective_vs_rollouts
from jaxquad.tune.report import success_by_parameter as success_by_parameter
