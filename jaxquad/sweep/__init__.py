"""Monte Carlo robustness sweeps (``jaxquad sweep``): configs, the sampler, variants, the
chunked and sharded runner, Parquet storage, the summary and the report figures.

The sampler is public for other studies (the gain tuner):

    from jaxquad.sweep import load_config, sample
    config = load_config("sweeps/robust.toml")
    params, in_axes = sample(config, np.arange(256), "float32")   # sample i from (seed, i)
"""

from jaxquad.sweep.config import SweepConfig as SweepConfig
from jaxquad.sweep.loading import load_config as load_config
from jaxquad.sweep.sampling import make_sampler as make_sampler
from jaxquad.sweep.sampling import sample as sample
from jaxquad.sweep.sampling import sample_one as sample_one
