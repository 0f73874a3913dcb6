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
    """Register ``${idol.project_root:}``, the simulated root's suffixes (``${idol.phones_suffix:...}``, ``field``,
    ``api``, ``site``, ``north``, ``carry``), ``${idol.required:...}`` and ``${idol.run_tags:...}``
    (W&B tags, :func:`idol_lightning.loggers.run_tags`) with OmegaConf (idempotent)."""
    resolvers = {"idol.project_root": lambda: str(PROJECT_ROOT), "idol.phones_suffix": phones_suffix,
                 "idol.field_suffix": field_suffix, "idol.api_suffix": api_suffix, "idol.site_suffix": site_suffix,
                 "idol.north_suffix": north_suffix, "idol.carry_suffix": carry_suffix, "idol.required": required,
                 "idol.run_tags": _run_tags}
    for name, resolver in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)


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
