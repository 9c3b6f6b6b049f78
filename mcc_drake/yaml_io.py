"""YAML reading for scenario, motion and sweep text: PyYAML's safe loader with YAML 1.2 floats
and booleans.

PyYAML implements YAML 1.1, where `1e4`, `1e-6` and `5.0e-6` are strings (a float needs a
dot and a signed exponent), so a weight written as 1e-6 in a scenario file or given as
`--set controller.ik.com_weight=1e4` would fail the type check as "not a number". This
loader reads them as YAML 1.2 does: as floats. Likewise YAML 1.1 reads yes/no/on/off as
booleans, so `--set controller.region.mode=off` arrived as False and was refused; here only
true/false (any case spelling YAML 1.2 allows) are booleans and `off` is the string "off".
"""

from __future__ import annotations

import re

import yaml


class _Loader(yaml.SafeLoader):
    pass


_FLOAT_12 = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
# The implicit resolvers are per first character: replace the float one for every start.
_Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers
         if tag not in ("tag:yaml.org,2002:float", "tag:yaml.org,2002:bool")]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))
_BOOL_12 = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_Loader.add_implicit_resolver("tag:yaml.org,2002:bool", _BOOL_12, list("tTfF"))


def load(text: str) -> object:
    """yaml.safe_load(text) with YAML 1.2 floats (1e4, 1e-6, 5.0e-6 are floats) and booleans
    (only true/false: yes, no, on, off are strings)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
