"""One pygame event queue, shared by the keyboard, the joystick and the viewer.

pygame has one event queue per process, and `pygame.event.get()` empties it:
whoever calls it first would steal the key presses of the others. So nobody
else calls it. `shared_pump()` is the one reader: each part `subscribe()`s and
drains its own copy of every raw event (the keyboard tracks held keys, the
joystick its buttons), while the session keys (space START, right arrow or n
SAVE, left arrow or r RERECORD, Esc or q STOP, as in LeRobot; closing the window
is STOP) go into one queue that `take_session_events()` hands out once, so a key
press reaches the recorder once even when the keyboard and the viewer both ask.

Import pygame from here (`from teleop.devices.pygame_events import pygame`): it
silences pygame's greeting before the first import.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
# A pad keeps working while the terminal, not our window, has the focus (SDL drops its events otherwise).
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")

import pygame  # noqa: E402

from teleop.devices.device import DeviceError, Event  # noqa: E402

SESSION_KEYS: dict[int, Event] = {
    pygame.K_SPACE: Event.START,
    pygame.K_RIGHT: Event.SAVE,
    pygame.K_n: Event.SAVE,
    pygame.K_LEFT: Event.RERECORD,
    pygame.K_r: Event.RERECORD,
    pygame.K_ESCAPE: Event.STOP,
    pygame.K_q: Event.STOP,
}


class Subscription:
    """One reader's copy of the raw pygame events; `drain()` returns those since its last call."""

    def __init__(self, pump: EventPump) -> None:
        self._pump = pump
        self.pending: list[pygame.event.Event] = []

    def drain(self) -> list[pygame.event.Event]:
        self._pump.fetch()
        events, self.pending = self.pending, []
        return events

    def close(self) -> None:
        self._pump.unsubscribe(self)


class EventPump:
    """The single caller of `pygame.event.get()`; see the module docstring."""

    def __init__(self) -> None:
        self._subscriptions: list[Subscription] = []
        self._session: list[Event] = []

    def subscribe(self, without_display: bool = False) -> Subscription:
        """A new reader of every raw event from now on; `without_display`: see `start_video`."""
        start_video(without_display)
        subscription = Subscription(self)
        self._subscriptions.append(subscription)
        return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        if subscription in self._subscriptions:
            self._subscriptions.remove(subscription)

    def fetch(self) -> None:
        """Empty pygame's queue into every subscription and the session queue."""
        if not pygame.display.get_init():
            return
        events = pygame.event.get()
        for event in events:
            if event.type == pygame.KEYDOWN and event.key in SESSION_KEYS:
                self._session.append(SESSION_KEYS[event.key])
            elif event.type == pygame.QUIT:
                self._session.append(Event.STOP)
        for subscription in self._subscriptions:
            subscription.pending.extend(events)

    def post_session(self, event: Event) -> None:
        """Queue a session event raised elsewhere (a joystick button)."""
        self._session.append(event)

    def take_session_events(self) -> list[Event]:
        """Session events since anyone last took them (each is handed out once)."""
        self.fetch()
        events, self._session = self._session, []
        return events


_PUMP = EventPump()


def shared_pump() -> EventPump:
    """The process-wide pump (pygame's queue is process-wide too)."""
    return _PUMP


def start_video(without_display: bool = False) -> None:
    """Initialise pygame's video subsystem, which carries the event queue; DeviceError if there is none.

    without_display: fall back to SDL's dummy video driver where no display opens
    (a joystick on a machine reached over SSH still sends its events; a keyboard
    needs a real window and does not ask for this).
    """
    if pygame.display.get_init():
        return
    try:
        pygame.display.init()
    except pygame.error as error:
        if not without_display:
            raise DeviceError(f"pygame has no video device ({error}); the keyboard and the viewer need a "
                              "display (use --headless with --device joystick or script)") from None
        os.environ["SDL_VIDEODRIVER"] = "dummy"
        pygame.display.init()


__all__ = ["SESSION_KEYS", "EventPump", "Subscription", "pygame", "shared_pump", "start_video"]
