"""Where the project lives, independent of the directory a command is launched from.

``PROJECT_ROOT`` is the checkout that holds ``conf/`` (the parent of this package). The config
resolver ``${idol.project_root:}`` returns it; ``conf/paths/default.yaml`` puts the data
(``data/``) and run folders (``outputs/``) under it unless the environment variable ``IDOL_ROOT``
names another root; ``${idol.phones_suffix:<mode>}``, ``${idol.field_suffix:<model>}`` and ``${idol.api_suffix:<model>}`` (and ``${idol.site_suffix:<site>}``, ``${idol.north_suffix:<north>}``, ``${idol.carry_suffix:<carry>}``) name a simulated root after its phones, building field, phone API (and site field, north, carrying mode)
(``conf/data/sim.yaml``). Registered on import of :mod:`idol_lightning`.
"""
from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

PROJECT_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = PROJECT_ROOT / "conf"


def register_resolvers() -> None:
    """Register ``${idol.project_root:}``, ``${idol.phones_suffix:...}``, ``${idol.field_suffix:...}``, ``${idol.api_suffix:...}`` and ``${idol.run_tags:...}``
    (W&B tags, :func:`idol_lightning.loggers.run_tags`) with OmegaConf (idempotent)."""
    if not OmegaConf.has_resolver("idol.project_root"):
        OmegaConf.register_new_resolver("idol.project_root", lambda: str(PROJECT_ROOT))
    if not OmegaConf.has_resolver("idol.phones_suffix"):
        OmegaConf.register_new_resolver("idol.phones_suffix", phones_suffix)
    if not OmegaConf.has_resolver("idol.field_suffix"):
        OmegaConf.register_new_resolver("idol.field_suffix", field_suffix)
    if not OmegaConf.has_resolver("idol.api_suffix"):
        OmegaConf.register_new_resolver("idol.api_suffix", api_suffix)
    if not OmegaConf.has_resolver("idol.site_suffix"):
        OmegaConf.register_new_resolver("idol.site_suffix", site_suffix)
    if not OmegaConf.has_resolver("idol.north_suffix"):
        OmegaConf.register_new_resolver("idol.north_suffix", north_suffix)
    if not OmegaConf.has_resolver("idol.carry_suffix"):
        OmegaConf.register_new_resolver("idol.carry_suffix", carry_suffix)
    if not OmegaConf.has_resolver("idol.required"):
        OmegaConf.register_new_resolver("idol.required", required)
    if not OmegaConf.has_resolver("idol.run_tags"):
        OmegaConf.register_new_resolver("idol.run_tags", _run_tags)


def phones_suffix(phones: str) -> str:
    """The folder-name suffix of a root simulated with ``phones`` (``data.simulate.phones``): none for
    ``single`` (``sim-<preset>-seed<N>``, the root written before phones could be chosen), else
    ``-phones_<mode>``. The mode itself is checked where the root is simulated."""
    return "" if phones == "single" else f"-phones_{phones}"


def field_suffix(field: str) -> str:
    """The folder-name suffix of a root simulated with the building field model ``field``
    (``data.simulate.field``): none for ``dipoles`` (the root written before field models could be
    chosen), else ``-field_<model>``."""
    return "" if field == "dipoles" else f"-field_{field}"


def api_suffix(api: str) -> str:
    """The folder-name suffix of a root simulated with the phone API model ``api``
    (``data.simulate.api``): none for ``vqf`` (the root written before API models could be chosen),
    else ``-api_<model>``."""
    return "" if api == "vqf" else f"-api_{api}"


def site_suffix(site: str) -> str:
    """The folder-name suffix of a root simulated with the site field ``site`` (``data.simulate.site``):
    none for ``default`` (the root written before sites could be chosen), else ``-site_<site>``."""
    return "" if site == "default" else f"-site_{site}"


def north_suffix(north: str) -> str:
    """The folder-name suffix of a root simulated with ``north`` (``data.simulate.north``): none for
    ``random`` (the root written before north could be chosen), else ``-north_<north>``."""
    return "" if north == "random" else f"-north_{north}"


def carry_suffix(carry: str) -> str:
    """The folder-name suffix of a root simulated with the carrying mode ``carry`` (``data.simulate.carry``):
    none for ``texting`` (the root written before carrying modes could be chosen), else ``-carry_<carry>``."""
    return "" if carry == "texting" else f"-carry_{carry}"


def required(what: str) -> None:
    """``${idol.required:<what>}``: a value an experiment cannot run without (``???`` would not do:
    merged over a group's default it keeps the default). Resolving it fails, naming ``what``."""
    raise ValueError(f"no value given: set {what} on the command line")


def _run_tags(*args):
    # Imported on first use, never at package import: importing Lightning before Hydra has set up
    # logging makes Lightning's loggers stop propagating, and their lines would miss the run's log file.
    from idol_lightning.loggers import run_tags

    return OmegaConf.create(run_tags(*args))
