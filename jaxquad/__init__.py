"""jaxquad: a differentiable, vectorised JAX simulator of an adaptive sliding-mode quadrotor
controller under input saturation and disturbances (SPEC.md).

The core is pure JAX: :func:`make` builds the parameter pytree of a preset and scenario,
:func:`simulate_metrics` / :func:`simulate` / :func:`simulate_batch` run it, and everything in
``Params`` can be batched with ``vmap`` or differentiated with ``grad``.
"""

from jaxquad._pytree import get_path as get_path
from jaxquad._pytree import leaf_paths as leaf_paths
from jaxquad._pytree import set_path as set_path
from jaxquad.closed_loop import Outputs as Outputs
from jaxquad.closed_loop import State as State
from jaxquad.closed_loop import derivative as derivative
from jaxquad.closed_loop import init as init
from jaxquad.compiled import simulate as simulate
from jaxquad.compiled import simulate_batch as simulate_batch
from jaxquad.compiled import simulate_metrics as simulate_metrics
from jaxquad.compiled import stack as stack
from jaxquad.disturbance import Disturbance as Disturbance
from jaxquad.metrics import Metrics as Metrics
from jaxquad.params import Gains as Gains
from jaxquad.params import Params as Params
from jaxquad.presets import PRESETS as PRESETS
from jaxquad.presets import SCENARIOS as SCENARIOS
from jaxquad.presets import make as make
from jaxquad.presets import table2_gains as table2_gains
from jaxquad.reference import FunctionReference as FunctionReference
from jaxquad.reference import SinusoidReference as SinusoidReference
from jaxquad.rollout import Horizon as Horizon
from jaxquad.rollout import Trajectory as Trajectory
from jaxquad.rollout import metrics_rollout as metrics_rollout
from jaxquad.rollout import trajectory_rollout as trajectory_rollout
from jaxquad.validation import check_gains as check_gains
from jaxquad.validation import check_params as check_params
