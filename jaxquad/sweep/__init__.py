"""Monte Carlo robustness sweeps (``jaxquad sweep``): configs, the sampler, variants, the
chunked and sharded runner, Parquet storage, the summary and the report figures.

    from jaxquad import sweep
    result = sweep.run(sweep.load_config("sweeps/robust.toml"), "out/robust")
    result.table                                   # pyarrow Table, one row per sample and variant
    print(sweep.format_table(result.summary))

The sampler is public for other studies (the gain tuner):

    params, in_axes = sweep.sample(config, np.arange(256), "float32")   # sample i from (seed, i)
"""

from jaxquad.sweep.config import SweepConfig as SweepConfig
from jaxquad.sweep.loading import load_config as load_config
from jaxquad.sweep.pipeline import Result as Result
from jaxquad.sweep.pipeline import rebuild as rebuild
from jaxquad.sweep.pipeline import run as run
from jaxquad.sweep.report import ecdf as ecdf
from jaxquad.sweep.report import heatmap as heatmap
from jaxquad.sweep.report import success_vs_parameters as success_vs_parameters
from jaxquad.sweep.report import worst_samples as worst_samples
from jaxquad.sweep.sampling import make_sampler as make_sampler
from jaxquad.sweep.sampling import sample as sample
from jaxquad.sweep.sampling import sample_one as sample_one
from jaxquad.sweep.summary import format_table as format_table
from jaxquad.sweep.variants import VARIANTS as VARIANTS
from jaxquad.sweep.variants import with_variant as with_variant
