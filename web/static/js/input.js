// Keyboard and gamepad to the protocol's action: {dx, dy, dtheta, kick, dive}.
//
// dx, dy, dtheta are fractions of the robot's top speed in its OWN frame
// (forward, left, counter-clockwise), each in [-1, 1]. The play page turns the
// field so that the human's robot starts facing up the screen, so "forward" is
// up and "left" is left at the start.
//
// Dead zone: a stick value with |v| <= psi is the device's noise and is sent as
// exactly 0; above it, the value is rescaled so the output still grows from 0 to 1.
// The default is the one stick dead zone of arena_core/protocol.py (arena teleop
// uses it too), read from the generated protocol module.

import { STICK_DEAD_ZONE } from "./protocol.js";

export const DEFAULT_DEAD_ZONE = STICK_DEAD_ZONE;

export const KEY_HELP = {
  striker: [
    ["W / S or ↑ / ↓", "walk forward / backward"],
    ["A / D", "step left / right"],
    ["Q / E or ← / →", "turn left / right"],
    ["Shift (held)", "half speed, for fine positioning"],
    ["Space", "kick (the ball must be at your feet)"],
  ],
  keeper: [
    ["W / S or ↑ / ↓", "walk forward / backward"],
    ["A / D", "step left / right"],
    ["Q / E or ← / →", "turn left / right"],
    ["Shift (held)", "half speed"],
    ["Z / C, or Space with A / D held", "dive to your left / right"],
  ],
  gamepad: [
    ["left stick", "walk (up: forward, sideways: step)"],
    ["right stick, sideways", "turn"],
    ["A (bottom face button)", "kick (striker); dive (keeper), to the side the left stick points"],
    ["B (right face button)", "give this trial up (before the kick), as G"],
  ],
};

/** |v| <= psi is noise (0); above, rescale so that psi..1 maps to 0..1. */
export function deadZone(v, psi) {
  if (!Number.isFinite(v)) return 0;
  const a = Math.abs(v);
  if (a <= psi) return 0;
  return Math.sign(v) * Math.min(1, (a - psi) / (1 - psi));
}

function clampUnit(v) {
  return Math.max(-1, Math.min(1, v));
}

export class InputController {
  constructor(role, { deadZonePsi = DEFAULT_DEAD_ZONE, target = window } = {}) {
    this.role = role;
    this.psi = deadZonePsi;
    this.keys = new Set();
    this.pressed = new Set(); // keys pressed since the last read: a quick tap is never lost
    this.source = "keyboard";
    this.gamepadIndex = null;
    this.gamepadButtonWasDown = false;
    this.gamepadTap = false;
    this.concedeWasDown = false;
    this._down = (e) => this.onKey(e, true);
    this._up = (e) => this.onKey(e, false);
    this._blur = () => this.keys.clear();
    target.addEventListener("keydown", this._down);
    target.addEventListener("keyup", this._up);
    window.addEventListener("blur", this._blur);
    window.addEventListener("gamepadconnected", (e) => {
      this.gamepadIndex = e.gamepad.index;
    });
  }

  onKey(e, down) {
    const k = e.code;
    const ours = [
      "KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE", "KeyZ", "KeyC", "Space",
      "ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", "ShiftLeft", "ShiftRight",
    ];
    if (!ours.includes(k)) return;
    if (e.target && ["INPUT", "SELECT", "TEXTAREA"].includes(e.target.tagName)) return;
    e.preventDefault();
    if (down) {
      if (!this.keys.has(k)) this.pressed.add(k);
      this.keys.add(k);
      this.source = "keyboard";
    } else {
      this.keys.delete(k);
    }
  }

  held(...codes) {
    return codes.some((c) => this.keys.has(c) || this.pressed.has(c));
  }

  keyboardAction() {
    const axis = (pos, neg) => (this.held(...pos) ? 1 : 0) - (this.held(...neg) ? 1 : 0);
    const slow = this.held("ShiftLeft", "ShiftRight") ? 0.5 : 1;
    const a = {
      dx: slow * axis(["KeyW", "ArrowUp"], ["KeyS", "ArrowDown"]),
      dy: slow * axis(["KeyA"], ["KeyD"]),
      dtheta: slow * axis(["KeyQ", "ArrowLeft"], ["KeyE", "ArrowRight"]),
      kick: false,
      dive: 0,
    };
    if (this.role === "striker") a.kick = this.held("Space");
    if (this.role === "keeper") {
      if (this.held("KeyZ")) a.dive = 1;
      else if (this.held("KeyC")) a.dive = -1;
      else if (this.held("Space") && a.dy !== 0) a.dive = Math.sign(a.dy);
    }
    return a;
  }

  gamepad() {
    const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()) : [];
    const live = pads.filter((p) => p && p.connected !== false);
    if (!live.length) return null;
    return live.find((p) => p.index === this.gamepadIndex) || live[0];
  }

  gamepadAction(pad) {
    const ax = (i) => (pad.axes && pad.axes.length > i ? Number(pad.axes[i]) : 0);
    const lx = deadZone(ax(0), this.psi);
    const ly = deadZone(ax(1), this.psi);
    const rx = deadZone(ax(2), this.psi);
    const b = pad.buttons && pad.buttons[0];
    const down = Boolean(b && (b.pressed || b.value > 0.5));
    const a = {
      // Stick up is negative in the standard mapping; left is negative too.
      dx: clampUnit(-ly),
      dy: clampUnit(-lx),
      dtheta: clampUnit(-rx),
      kick: false,
      dive: 0,
    };
    if (this.role === "striker") a.kick = down;
    if (this.role === "keeper" && down && a.dy !== 0) a.dive = Math.sign(a.dy);
    const active = down || a.dx !== 0 || a.dy !== 0 || a.dtheta !== 0;
    return { action: a, active };
  }

  /** The pad's B button (standard mapping 1) went down since the last call: the player gives
   * the trial up, as with G (arena teleop's pad B too). */
  concedePressed() {
    const pad = this.gamepad();
    const b = pad && pad.buttons && pad.buttons[1];
    const down = Boolean(b && (b.pressed || b.value > 0.5));
    const edge = down && !this.concedeWasDown;
    this.concedeWasDown = down;
    return edge;
  }

  /** The action to send now; clears the taps seen since the last call. */
  read() {
    const kb = this.keyboardAction();
    this.pressed.clear();
    const idle = kb.dx === 0 && kb.dy === 0 && kb.dtheta === 0 && !kb.kick && !kb.dive;
    if (!idle) {
      this.source = "keyboard";
      return kb;
    }
    const pad = this.gamepad();
    if (!pad) return kb;
    const g = this.gamepadAction(pad);
    if (g.active) this.source = "gamepad";
    return g.action;
  }

  destroy(target = window) {
    target.removeEventListener("keydown", this._down);
    target.removeEventListener("keyup", this._up);
    window.removeEventListener("blur", this._blur);
  }
}
