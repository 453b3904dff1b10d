"""Worst-case disturbance search (``jaxquad attack``): the bounded family (:mod:`.family`), its
config (:mod:`.config`), gradient ascent and random search (:mod:`.search`), the outputs
(:mod:`.report`) and the command (:mod:`.cli`)."""
