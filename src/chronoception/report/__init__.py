"""The reproduction report: ``report.html`` and its PNG figures, from results.json alone.

* :data:`SECTIONS` - the page's sections in order, one module each under
  :mod:`chronoception.report.sections` (:class:`Section`: heading, body, figure);
* :func:`render_report` / :func:`write_report` - the page and figures of a results dict;
* :func:`read_results` - a saved results.json (``chronoception report``);
* :mod:`chronoception.report.browser` - the page checked in headless Chromium.

The names below are imported from their modules on first use (:mod:`chronoception.lazy`),
so that ``chronoception report --help`` does not load the figures' stack.
"""

from typing import TYPE_CHECKING

from chronoception.lazy import lazy_exports

if TYPE_CHECKING:
    from .build import *
    from .section import *
    from .sections import *
else:
    __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)
