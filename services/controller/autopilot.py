"""What the autopilot tells the operator, as events (pure: no clock, no IO; ``now`` [s]).

* :class:`TextFilter`: each STATUSTEXT of the vehicle becomes an ``autopilot`` Notice, its
  MAV_SEVERITY mapped to a level (EMERGENCY..ERROR -> error, WARNING -> warning, others info).
  The same text is passed at most once per ``period`` [s]; the next one that passes says how
  many were held back. A text that explains a refusal is never lost: :meth:`TextFilter.explain`
  passes it even when the limit held it back (so such a text goes out once per refused attempt,
  which the retry back-off spaces 2 to 10 s apart).
* :class:`RefusalLog`: a refused GUIDED or arming becomes a ``warning`` Notice that says the
  autopilot's reason, once per distinct (step, reason); the controller keeps retrying with a
  growing back-off (:func:`retry_delay`) and says so in that warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocol.messages import Notice

EMERGENCY, ALERT, CRITICAL, ERROR, WARNING, NOTICE, INFO, DEBUG = range(8)  # MAV_SEVERITY
SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")

RETRY_FIRST = 2.0  # [s] first back-off after a refused engagement
RETRY_MAX = 10.0  # [s] longest back-off


def level_of(severity: int) -> str:
    """Event level of a MAV_SEVERITY."""
    return "error" if severity <= ERROR else ("warning" if severity == WARNING else "info")


def severity_name(severity: int) -> str:
    return SEVERITY_NAMES[severity] if 0 <= severity < len(SEVERITY_NAMES) else str(severity)


def retry_delay(refusals: int) -> float:
    """[s] to wait after the ``refusals``-th refusal in a row (1, 2, ...): 2, 4, 8, 10, 10 ..."""
    return min(RETRY_MAX, RETRY_FIRST * 2.0 ** max(0, refusals - 1))


@dataclass
class _Seen:
    last_passed: float
    held: int = 0  # held back since last_passed


@dataclass
class TextFilter:
    """Rate limit per text: ``period`` [s] between two events of the same text."""

    period: float = 10.0
    max_texts: int = 512  # texts remembered (the oldest forgotten first)
    seen: dict[str, _Seen] = field(default_factory=dict)
    passed: int = 0
    held: int = 0

    def _notice(self, severity: int, text: str, held: int, now: float, explains: bool) -> Notice:
        self.passed += 1
        data: dict[str, object] = {"severity": severity_name(severity), "text": text}
        if held:
            data["repeated"] = held
        if explains:
            data["explains_refusal"] = True
        more = f" (and {held} more time{'s' if held != 1 else ''} since)" if held else ""
        return Notice(kind="autopilot", level=level_of(severity), message=f"{text}{more}",
                      data=data)

    def offer(self, severity: int, text: str, now: float) -> Notice | None:
        """The Notice of one STATUSTEXT, or None when the same text passed less than ``period`` ago."""
        s = self.seen.get(text)
        if s is not None and now - s.last_passed < self.period:
            s.held += 1
            self.held += 1
            return None
        held = s.held if s is not None else 0
        self.seen.pop(text, None)
        self.seen[text] = _Seen(now)
        while len(self.seen) > self.max_texts:
            self.seen.pop(next(iter(self.seen)))
        return self._notice(severity, text, held, now, False)

    def explain(self, severity: int, text: str, now: float) -> Notice | None:
        """``text`` explains a refusal: its Notice if the limit held it back since it last
        passed (so it is not lost), else None (it went out already)."""
        s = self.seen.get(text)
        if s is None or s.held == 0:
            return None if s is not None else self._notice(severity, text, 0, now, True)
        held, s.held, s.last_passed = s.held, 0, now
        return self._notice(severity, text, held - 1, now, True)


@dataclass
class RefusalLog:
    """Refused engagements: one warning per distinct (step, reason), and the back-off."""

    said: set[tuple[str, str]] = field(default_factory=set)
    in_a_row: int = 0
    last: dict[str, object] | None = None

    def refused(self, step: str, result: str | None, reason: str | None,
                now: float) -> tuple[float, Notice | None]:
        """A refusal at ``step`` (``GUIDED``, ``arm``, ...): the delay [s] before the next attempt
        and the warning to raise (None when this reason was said already)."""
        self.in_a_row += 1
        delay = retry_delay(self.in_a_row)
        why = reason or result or "no answer"
        self.last = {"step": step, "result": result, "reason": reason, "at": now,
                     "attempts": self.in_a_row}
        key = (step, why)
        if key in self.said:
            return delay, None
        self.said.add(key)
        what = "set GUIDED" if step == "GUIDED" else ("arm" if step == "arm" else f"engage ({step})")
        text = f"the autopilot refused to {what}: {why}" if reason else f"could not {what}: {why}"
        return delay, Notice(kind="warning", level="warning",
                             message=f"{text}; retrying every {retry_delay(99):g} s at most",
                             data={"step": step, "result": result, "reason": reason})

    def engaged(self) -> None:
        """Engaged: the back-off starts again and a reason may be said again after a new refusal."""
        self.in_a_row = 0
        self.said.clear()
        if self.last is not None:
            self.last = {**self.last, "resolved": True}
