"""jaxquad: a differentiable, vectorised JAX simulator of an adaptive sliding-mode quadrotor
controller under input saturation and disturbances (docs/model.md).

The core is pure JAX: :func:`make` builds the parameter pytree of a preset and scenario
(:func:`build_params` with gains, a disturbance and values by path), :func:`simulate_metrics` /
:func:`simulate` / :func:`simulate_batch` run it, and everything in ``Params`` can be batched
(:func:`batch` by path, :func:`stack` from single runs) or differentiated with ``grad``. The
studies are subpackages with one ``run`` each: :mod:`jaxquad.sweep`, :mod:`jaxquad.tune`,
:mod:`jaxquad.attack`; :mod:`jaxquad.runs` writes single runs; :mod:`jaxquad.cli` is the command
line over all of them.
"""

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

from jaxquad._pytree import get_path as get_path
from jaxquad._pytree import leaf_paths as leaf_paths
from jaxquad._pytree import set_path as set_path
from jaxquad.model import disturbance as disturbance
from jaxquad.model.closed_loop import Outputs as Outputs
from jaxquad.model.closed_loop import State as State
from jaxquad.model.closed_loop import derivative as derivative
from jaxquad.model.closed_loop import init as init
from jaxquad.model.disturbance import Disturbance as Disturbance
from jaxquad.model.params import Gains as Gains
from jaxquad.model.params import Params as Params
from jaxquad.model.presets import PRESETS as PRESETS
from jaxquad.model.presets import SCENARIOS as SCENARIOS
from jaxquad.model.presets import build_params as build_params
from jaxquad.model.presets import make as make
from jaxquad.model.presets import table2_gains as table2_gains
from jaxquad.model.reference import FunctionReference as FunctionReference
from jaxquad.model.reference import SinusoidReference as SinusoidReference
from jaxquad.model.validation import check_gains as check_gains
from jaxquad.model.validation import check_params as check_params
from jaxquad.sim.batch import batch as batch
from jaxquad.sim.compiled import simulate as simulate
from jaxquad.sim.compiled import simulate_batch as simulate_batch
from jaxquad.sim.compiled import simulate_metrics as simulate_metrics
from jaxquad.sim.compiled import stack as stack
from jaxquad.sim.metrics import Metrics as Metrics
from jaxquad.sim.rollout import Horizon as Horizon
from jaxquad.sim.rollout import Trajectory as Trajectory
from jaxquad.sim.rollout import metrics_rollout as metrics_rollout
from jaxquad.sim.rollout import trajectory_rollout as trajectory_rollout

try:
    __version__ = _version("jaxquad")
except _PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0.0.0+unknown"
