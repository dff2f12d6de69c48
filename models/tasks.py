"""The paper's task geometry: a compatibility layer (issue 14, layout).

The geometry of the paper's two demonstrations (the RCM cone of section IV,
the sine and straight paths of section V, the Euler-angle helpers) lives in
the fixture library, :mod:`models.fixtures.paper`; this module re-exports
every name of it, public and private, so that ``models.tasks.SinePath`` and
``from models.tasks import RcmCone`` keep working (they are the same
objects).

>>> from models.fixtures import paper
>>> SinePath is paper.SinePath and PATH_WAVELENGTH == paper.PATH_WAVELENGTH
True
"""

from .fixtures import paper as _paper

globals().update({k: v for k, v in vars(_paper).items()
                  if not (k.startswith("__") and k.endswith("__")) or k == "__all__"})
