"""Kernel families: a registry of named kernel structures, and the command-line kernel spec.

A family is a name for a list of term kinds (:mod:`.terms`): ``ou`` (the paper's
OU kernel, eq. (4)), ``ou2`` (two OU terms), ``matern32`` (a Matern-3/2 term).
``calibrate(kernel=name)`` and ``chronoception calibrate --kernel name`` look the
name up here; ``ouJ`` (J OU terms) and ``kind+kind`` sums (``ou+matern32``) are
understood without registration.  Registering a new family is one call of
:func:`register_kernel_family`; a new *kind* of term is one :class:`.terms.Term`
subclass added to :data:`.terms.TERM_KINDS`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .kernels import OUKernel, OUSumKernel, StateSpaceKernel, SumKernel
from .terms import TERM_KINDS, Matern32Term, OUTerm, Term

__all__ = [
    "KERNEL_FAMILIES",
    "KernelFamily",
    "get_kernel_family",
    "kernel_family_names",
    "kernel_from_spec",
    "register_kernel_family",
]


@dataclass(frozen=True)
class KernelFamily:
    """A named kernel structure: the kinds of its terms, in order.

    ``template()`` is a kernel of these terms with unit parameters; the
    calibration reads its ``theta`` layout, bounds and starting points from it.
    """

    name: str
    term_types: tuple[type[Term], ...]
    description: str = ""

    def template(self) -> StateSpaceKernel:
        """A kernel of these terms (rates 1, scales 1, noise 1)."""
        terms = [cls.from_values([1.0] * len(cls.parameter_names)) for cls in self.term_types]
        return SumKernel(terms=terms, noise=1.0).simplify()


#: kernel families by name; ``ouJ`` (any J) and ``kind+kind`` sums are also understood
KERNEL_FAMILIES: dict[str, KernelFamily] = {}


def register_kernel_family(family: KernelFamily) -> KernelFamily:
    """Add a family to :data:`KERNEL_FAMILIES` (its name must be new)."""
    key = family.name.strip().lower()
    if key in KERNEL_FAMILIES or key == "auto":
        raise ValueError(f"kernel family {family.name!r} is already registered")
    KERNEL_FAMILIES[key] = family
    return family


register_kernel_family(KernelFamily("ou", (OUTerm,), "the paper's OU kernel (one OU term)"))
register_kernel_family(KernelFamily("ou2", (OUTerm, OUTerm), "two OU terms (rough + slow)"))
register_kernel_family(
    KernelFamily("matern32", (Matern32Term,), "one Matern-3/2 term (smooth at short lags)")
)


def kernel_family_names() -> tuple[str, ...]:
    """Registered family names, in registration order."""
    return tuple(KERNEL_FAMILIES)


#: the most terms a composed family may have (``ou8``, or eight kinds summed): each term
#: adds a rate and a scale, and a log identifies two or three time scales at most
MAX_TERMS = 8


def get_kernel_family(name: str) -> KernelFamily:
    """The family called ``name``: registered, ``ouJ`` (J OU terms) or ``kind+kind+...``,
    of at most :data:`MAX_TERMS` terms."""
    key = name.strip().lower() if isinstance(name, str) else ""
    if key in KERNEL_FAMILIES:
        return KERNEL_FAMILIES[key]
    j = int(key[2:]) if key.startswith("ou") and key[2:].isascii() and key[2:].isdigit() else 0
    parts = key.split("+")
    composed = len(parts) > 1 and all(p in TERM_KINDS for p in parts)
    n_terms = j if j >= 1 else len(parts) if composed else 0
    if n_terms > MAX_TERMS:
        raise ValueError(
            f"kernel family {name!r} has {n_terms} terms; at most {MAX_TERMS} are fitted "
            "(a log identifies two or three time scales: try ou2, or 'auto')"
        )
    if j >= 1:
        return KernelFamily(key, (OUTerm,) * j, f"{j} OU terms")
    if composed:
        return KernelFamily(key, tuple(TERM_KINDS[p] for p in parts), "sum of terms")
    raise ValueError(
        f"unknown kernel family {name!r}: expected one of {', '.join(KERNEL_FAMILIES)}, "
        f"ouJ (J OU terms, e.g. ou3) or a sum of term kinds ({'+'.join(TERM_KINDS)})"
    )


# ----------------------------------------------------------------------------- parsing
def _spec_fields(spec: str, body: str) -> dict[str, str]:
    fields: dict[str, str] = {}
    for part in filter(None, (p.strip() for p in body.split(","))):
        key, eq, value = part.partition("=")
        if not eq:
            raise ValueError(f"kernel spec {spec!r}: expected key=value pairs, got {part!r}")
        fields[key.strip().lower()] = value.strip()
    return fields


def _spec_number(spec: str, text: str, key: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"kernel spec {spec!r}: {key} must be a number, got {text!r}") from None


def _terms_from_spec(spec: str, family: KernelFamily, fields: dict[str, str]) -> StateSpaceKernel:
    """``matern32:rate=2,scale=1,noise=0.1``; several terms: ``rates=a/b`` (plural, ``/``)."""
    n = len(family.term_types)
    names = {p for cls in family.term_types for p in cls.parameter_names}
    allowed = {"noise"} | (names if n == 1 else {f"{p}s" for p in names})
    unknown = set(fields) - allowed
    if unknown or ("rate" if n == 1 else "rates") not in fields:
        raise ValueError(
            f"kernel spec {spec!r}: a {family.name} kernel takes {', '.join(sorted(allowed))} "
            f"({'rate' if n == 1 else 'rates=a/b'} required)"
        )
    terms: list[Term] = []
    for j, cls in enumerate(family.term_types):
        values = []
        for p in cls.parameter_names:
            text = fields.get(p if n == 1 else f"{p}s", "1")
            parts = text.split("/") if n > 1 else [text]
            if n > 1 and len(parts) != n:
                raise ValueError(f"kernel spec {spec!r}: {p}s needs {n} values separated by /")
            values.append(_spec_number(spec, parts[j] if n > 1 else parts[0], p))
        terms.append(cls.from_values(values))
    noise = _spec_number(spec, fields.get("noise", "0"), "noise")
    return SumKernel(terms=terms, noise=noise).simplify()


def kernel_from_spec(spec: str) -> StateSpaceKernel:
    """Parse a kernel written on a command line.

    ``"rate=0.65,noise=0.2,scale=1"`` (an OU kernel; ``ou:`` prefix optional),
    ``"ou2:rates=0.5/3,scales=1/0.5,noise=0.3"`` (a sum of OU terms, values of the
    terms separated by ``/``) or any registered family, e.g.
    ``"matern32:rate=2,scale=1,noise=0.1"``.  Missing ``noise`` is 0, missing
    ``scale`` 1.
    """
    text = spec.strip()
    family, _, body = text.partition(":") if ":" in text else ("ou", "", text)
    family = family.strip().lower()
    fields = _spec_fields(spec, body)

    def num(text: str, key: str) -> float:
        return _spec_number(spec, text, key)

    if family == "ou":
        unknown = set(fields) - {"rate", "noise", "scale"}
        if unknown or "rate" not in fields:
            raise ValueError(
                f"kernel spec {spec!r}: an OU kernel takes rate=..., noise=..., scale=... (rate required)"
            )
        return OUKernel(
            rate=num(fields["rate"], "rate"),
            noise=num(fields.get("noise", "0"), "noise"),
            scale=num(fields.get("scale", "1"), "scale"),
        )
    if family.startswith("ou") and family[2:].isdigit():
        unknown = set(fields) - {"rates", "noise", "scales"}
        if unknown or "rates" not in fields or "scales" not in fields:
            raise ValueError(
                f"kernel spec {spec!r}: a sum of OU terms takes rates=a/b, scales=c/d, noise=..."
            )
        rates = [num(v, "rates") for v in fields["rates"].split("/")]
        scales = [num(v, "scales") for v in fields["scales"].split("/")]
        if len(rates) != int(family[2:]) or len(scales) != len(rates):
            raise ValueError(f"kernel spec {spec!r}: {family} needs {family[2:]} rates and scales")
        return OUSumKernel(rates=rates, scales=scales, noise=num(fields.get("noise", "0"), "noise"))
    try:
        fam = get_kernel_family(family)
    except ValueError:
        raise ValueError(
            f"kernel spec {spec!r}: unknown family {family!r} (expected ou, ouJ (e.g. ou2), "
            f"{', '.join(f for f in KERNEL_FAMILIES if not f.startswith('ou'))} or kind+kind)"
        ) from None
    return _terms_from_spec(spec, fam, fields)
