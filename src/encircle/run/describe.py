"""What a run was, in words: the control law that ran and the conditions it ran under.

Both are read from a result's parameters (:attr:`encircle.run.result.Result.params`, the
record :func:`encircle.model.registry.scenario_params` writes and a saved file keeps), so a
loaded result is described as the one simulated. The figures' titles
(:mod:`encircle.outputs`), the repr and the notebook card of a result use them.

:func:`law_text` names the law with its own parameters: ``"fractional law (τ = −0.1,
k₁ = 1 s⁻², k₂ = 1.6 s⁻¹; α₁ = 0.8, α₂ = 0.8889)"``, ``"bounded law (k₁ = 1 s⁻², ...,
sₚ = 20 m, sᵥ = 5 m/s)"``, and a user's law by the name its file gives it.
:func:`conditions` lists the conditions that are not ideal (messages, faults, wind, the
observer in the loop, measurement noise, sampled control, approximate neighbour
accelerations, actuator limits), one ``(label, text)`` each; an ideal run has none.
"""

from __future__ import annotations

import math

from encircle.model.laws.base import ControlLaw
from encircle.model.parameters import params_of
from encircle.model.registry import law_class, sections

__all__ = ["law_parameters", "law_text", "conditions", "conditions_text", "symbol", "number"]

#: parameter names written with a Greek letter
_GREEK = {"alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "epsilon": "ε", "eta": "η",
          "theta": "θ", "kappa": "κ", "lambda": "λ", "mu": "μ", "nu": "ν", "xi": "ξ",
          "rho": "ρ", "sigma": "σ", "tau": "τ", "phi": "φ", "psi": "ψ", "omega": "ω"}
#: the subscripts Unicode has (a name whose index has another letter keeps ``_index``)
_SUB = dict(zip("0123456789aehijklmnoprstuvx", "₀₁₂₃₄₅₆₇₈₉ₐₑₕᵢⱼₖₗₘₙₒₚᵣₛₜᵤᵥₓ"))
#: the parameter units as a reader writes them
_UNITS = {"s-1": "s⁻¹", "s-2": "s⁻²", "m/s^2": "m/s²"}
#: keys of a result's parameters that are not a section's parameters
_RECORD = {"name", "n", "law", "delta", "target", "observer", "noise", "wind", "comm",
           "faults", "reslot"}


def symbol(name: str) -> str:
    """A parameter's name as a title writes it: ``"k1"`` -> ``"k₁"``, ``"tau"`` -> ``"τ"``,
    ``"alpha2"`` -> ``"α₂"``, ``"s_p"`` -> ``"sₚ"``; any other name as it is."""
    base, sep, sub = name.partition("_")
    if not sep:  # trailing digits are the index: k1, alpha2
        k = len(base.rstrip("0123456789"))
        base, sub = base[:k], base[k:]
    head = _GREEK.get(base, base)
    if not sub:
        return head
    if all(c in _SUB for c in sub):
        return head + "".join(_SUB[c] for c in sub)
    return f"{head}_{sub}"


def number(value, digits: int = 4) -> str:
    """A parameter's value in ``digits`` significant digits, with a true minus sign."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    return f"{value:.{digits}g}".replace("-", "\u2212")


def law_parameters(params: dict) -> tuple[dict, dict, dict]:
    """The law's own parameters in ``params``, its derived quantities and the units.

    Returns
    -------
    own : dict
        Name -> value of the parameters the law declares beyond those every law shares
        (:class:`~encircle.model.laws.base.ControlLaw`: ``neighbour_accel``, ...), in
        declaration order.
    derived : dict
        Name -> value of the quantities the law derives from them (the fractional law's
        ``alpha1``, ``alpha2``), as recorded.
    units : dict
        Name -> unit of the own parameters (as a reader writes it; empty for none).

    A law this process cannot import (a user's module, missing here) is known by its
    record alone: its parameters are then the numbers no other section declares.
    """
    shared = {name for name, _ in params_of(ControlLaw)}
    try:
        cls = law_class(params["law"])
    except Exception:  # noqa: BLE001 - no law recorded, or its module is not importable
        cls = None
    if cls is not None:
        decl = [(name, p) for name, p in params_of(cls) if name not in shared]
        own = {name: params[name] for name, _ in decl if name in params}
        units = {name: _UNITS.get(p.unit, p.unit) for name, p in decl}
        try:
            names = set(cls(**own).derived())
        except Exception:  # noqa: BLE001 - a record this version's law refuses
            names = set()
        derived = {k: params[k] for k in names if k in params}
        return own, dict(sorted(derived.items())), units
    other = shared | _RECORD | {name for sec in ("graph", "uav") for c in sections()[sec]
                                for name, _ in params_of(c)}
    own = {k: v for k, v in params.items()
           if k not in other and isinstance(v, (int, float)) and not isinstance(v, bool)}
    return own, {}, {}


def law_text(params: dict) -> str:
    """The law that ran, with its own parameters and then its derived quantities:
    ``"fractional law (τ = −0.1, k₁ = 1 s⁻², k₂ = 1.6 s⁻¹; α₁ = 0.8, α₂ = 0.8889)"``;
    ``""`` for a record without a law (a record with ``tau`` and no law, encircle 0.1.0's,
    is the fractional law's)."""
    law = params.get("law")
    if law is None and "tau" in params:
        law = "fractional"
        params = {**params, "law": law}
    if not law:
        return ""
    own, derived, units = law_parameters(params)
    parts = ", ".join(f"{symbol(k)} = {number(v)}" + (f" {units[k]}" if units.get(k) else "")
                      for k, v in own.items())
    more = ", ".join(f"{symbol(k)} = {number(v)}" for k, v in derived.items())
    inner = "; ".join(x for x in (parts, more) if x)
    return f"{law} law" + (f" ({inner})" if inner else "")


def _positive(x) -> bool:
    if isinstance(x, (list, tuple)):  # a per-UAV limit (a mixed fleet): any UAV's
        return any(_positive(e) for e in x)
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _g(x, unit="") -> str:
    if isinstance(x, (list, tuple)):  # per UAV; None (no limit) as inf
        x = "(" + ", ".join("inf" if e is None else f"{e:g}" for e in x) + ")"
        return x + (f" {unit}" if unit else "") + " per UAV"
    return f"{x:g}" + (f" {unit}" if unit else "")


def conditions(params: dict) -> list[tuple[str, str]]:
    """The conditions of a run that are not ideal, ``[(label, text), ...]`` in a fixed order
    (empty for an ideal run).

    ``"observer in the loop"`` (the law uses the observer's speed estimates,
    ``controller.speed_source = "observer"``), ``"messages"`` (broadcast period, latency,
    jitter, loss, ``[comm]``), ``"faults"`` (each fault, and the reslot policy), ``"wind"``,
    ``"measurement noise"`` (on the observer's measurements, and the law's under
    ``noise.feedback = "measured"``), ``"measured feedback"`` (the target's measurement),
    ``"GPS speed"`` (``controller.speed_source = "gps"``), ``"sampled control"``
    (zero-order hold), ``"neighbour accelerations"`` (other than the exact solve) and
    ``"actuator limits"``. A key missing from the record (an older file) counts as ideal.
    """
    out = []
    p = params
    if p.get("speed_source") == "observer":
        obs = p.get("observer") or {}
        tau_o = obs.get("tau_o") if isinstance(obs, dict) else None
        out.append(("observer in the loop", "the law uses the observer's speed estimates"
                    + (f" (τₒ = {number(tau_o)})" if tau_o is not None else "")))
    comm = p.get("comm") or {}
    if isinstance(comm, dict) and _positive(comm.get("period")):
        parts = [f"every {_g(comm['period'], 's')}"]
        for key, label in (("latency", "latency"), ("jitter", "jitter")):
            if _positive(comm.get(key)):
                parts.append(f"{label} {_g(comm[key], 's')}")
        if _positive(comm.get("loss")):
            parts.append(f"{100 * comm['loss']:g} % lost")
        if comm.get("hold") == "extrapolate":
            parts.append("extrapolated")
        out.append(("messages", ", ".join(parts)))
    faults = p.get("faults") or []
    if faults:
        text = ", ".join(f"uav{f.get('uav')} {f.get('kind', 'drop')} at {_g(f.get('t', 0.0), 's')}"
                         for f in faults if isinstance(f, dict))
        if p.get("reslot") not in (None, "none"):
            text += f"; reslot {p['reslot']}"
        out.append(("faults", text))
    wind = p.get("wind") or {}
    if isinstance(wind, dict):
        vel = wind.get("velocity") or (0.0, 0.0)
        parts = []
        if any(v != 0 for v in vel):
            parts.append(f"({', '.join(f'{v:g}' for v in vel)}) m/s")
        if _positive(wind.get("gust_std")):
            parts.append(f"gusts {_g(wind['gust_std'], 'm/s')} rms"
                         + (f" over {_g(wind['gust_tau'], 's')}" if "gust_tau" in wind else ""))
        if parts:
            out.append(("wind", ", ".join(parts)))
    noise = p.get("noise") or {}
    if isinstance(noise, dict):
        parts = []
        if _positive(noise.get("position_std")):
            parts.append(f"position {_g(noise['position_std'], 'm')}")
        if _positive(noise.get("heading_std")):
            parts.append(f"heading {_g(noise['heading_std'], 'rad')}")
        measured = noise.get("feedback") == "measured"
        if parts:
            out.append(("measurement noise", ", ".join(parts) + " rms, on the "
                        + ("measurements the law uses" if measured
                           else "observer's measurements")))
        if measured:
            tparts = [f"every {_g(noise['target_period'], 's')}"
                      if _positive(noise.get("target_period")) else "continuous"]
            if _positive(noise.get("target_latency")):
                tparts.append(f"latency {_g(noise['target_latency'], 's')}")
            for key, label, unit in (("target_position_std", "position", "m"),
                                     ("target_velocity_std", "velocity", "m/s")):
                if _positive(noise.get(key)):
                    tparts.append(f"{label} {_g(noise[key], unit)} rms")
            out.append(("measured feedback", "the law uses the measured states; the target "
                        "measured " + ", ".join(tparts)))
    if p.get("speed_source") == "gps":
        std = noise.get("speed_std") if isinstance(noise, dict) else None
        out.append(("GPS speed", "the law uses a GPS ground speed"
                    + (f" ({_g(std, 'm/s')} rms)" if _positive(std) else "")))
    if _positive(p.get("sample_period")):
        out.append(("sampled control", f"zero-order hold every {_g(p['sample_period'], 's')}"))
    mode = p.get("neighbour_accel")
    if mode not in (None, "exact"):
        out.append(("neighbour accelerations", f"{mode}" + (f" ({p['rounds']} rounds)"
                                                           if mode == "rounds" and "rounds" in p
                                                           else "")))
    limits = [f"|v′| ≤ {_g(p['max_accel'], 'm/s²')}" if _positive(p.get("max_accel")) else "",
              f"|φ′| ≤ {_g(p['max_turn_rate'], 'rad/s')}"
              if _positive(p.get("max_turn_rate")) else "",
              f"bank ≤ {_g(p['max_bank'], 'rad')}" if _positive(p.get("max_bank")) else "",
              f"roll rate ≤ {_g(p['max_roll_rate'], 'rad/s')}"
              if _positive(p.get("max_roll_rate")) else ""]
    if any(limits):
        out.append(("actuator limits", ", ".join(x for x in limits if x)))
    return out


def conditions_text(params: dict) -> str:
    """:func:`conditions` in one line, ``"messages: every 0.1 s, 10 % lost; wind: ..."``
    (``""`` for an ideal run)."""
    return "; ".join(f"{label}: {text}" for label, text in conditions(params))
