"""The methods: one object each, in one registry.

Registering a method (:func:`register`) makes it appear in
:func:`driftlib.benchmark.run_grid`, the tables, the figures, the
comparison across datasets and ``reproduce --methods`` - no other edit.
Adding a method is one new file in this folder that defines it and
registers it: every module here is imported with the package, the built-in
ones first in their order below, then the others by name (or register it
from the user's own code).

========================  ========================================  ==================
name                      what                                      labels / session
========================  ========================================  ==================
``baseline``              naive model, trained on the base only     0
``tl``                    Thuruthel et al. 2020 transfer learning   whole recording
``rr_no_adaptive``        the paper's ablation (replay + LwF)       whole recording
``cl``                    the paper's method                        whole recording
``finetune``              whole network per task (lower bound)      whole recording
``joint``                 all data so far (upper bound)             whole recording
``rezero``                rest-offset removal                       0
``linear_recal``          gain/offset map on one cycle              200 (at 30 Hz)
``ot_map``                optimal-transport input map (Kim 2020)    0
``ewc``                   elastic weight consolidation              whole recording
``driftlib``              routed experts, one per session           whole recording
``driftlib_label_free``   its label-free mode (rest re-zeroing)     0
========================  ========================================  ==================
"""
from .registry import (get_method, method_color, method_label, method_names, register, registered,
                       resolve, unregister)
from .base import ContinualMethod, Context, InputCorrection, Method

# The built-in methods register themselves on import, in this order (the tables' order);
# any other module of this folder (a user's new method) after them, by name.
from . import paper, finetune, joint, rezero, linear_recal, ot_map, ewc, routed  # noqa: E402,F401


def _import_the_other_modules() -> None:
    import importlib
    import pkgutil

    for module in sorted(m.name for m in pkgutil.iter_modules(__path__)):
        importlib.import_module(f"{__name__}.{module}")


_import_the_other_modules()

PAPER_METHODS = ("baseline", "tl", "rr_no_adaptive", "cl")

__all__ = ["Method", "ContinualMethod", "InputCorrection", "Context", "register", "unregister",
           "get_method", "method_names", "registered", "resolve", "method_label", "method_color",
           "PAPER_METHODS"]
