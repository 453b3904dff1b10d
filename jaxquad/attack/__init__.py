"""Worst-case disturbance search (``jaxquad attack``): the bounded family (:mod:`.family`), its
config (:mod:`.config`), gradient ascent and random search (:mod:`.search`), the outputs
(:mod:`.report`) and the whole run (:func:`run`, in :mod:`.pipeline`).

    from jaxquad import attack
    record = attack.run("attacks/default.toml", "out/attack", horizon=jq.Horizon(20.0, 1e-3))
"""

from jaxquad.attack.config import AttackConfig as AttackConfig
from jaxquad.attack.config import load_config as load_config
from jaxquad.attack.pipeline import run as run
