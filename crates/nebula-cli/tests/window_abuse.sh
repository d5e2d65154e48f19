#!/bin/sh
# Run under xvfb-run by the viewer test: starts `nebula view "$@"`, resizes the window down to one
# pixel and past the screen, hides and shows it, drags with both buttons, flies and presses F12,
# then interrupts it.
# Prints "alive after <step>" for each step survived and "exit <code>" at the end.
set -u
"$NEBULA" view "$@" 2>viewer.log &
pid=$!

window=""
for _ in $(seq 120); do
    window=$(xdotool search --pid "$pid" --name nebula 2>/dev/null | head -n 1)
    [ -n "$window" ] && break
    sleep 0.5
done
[ -n "$window" ] || { echo "no window"; kill "$pid"; exit 1; }
sleep 3

alive() {
    sleep 1.5
    kill -0 "$pid" 2>/dev/null || { echo "died at $1"; cat viewer.log; exit 1; }
    echo "alive after $1"
}

xdotool windowsize "$window" 1 1; alive "resize to 1x1"
xdotool windowsize "$window" 2400 1600; alive "resize past the screen"
xdotool windowunmap "$window"; alive "unmap"
xdotool windowmap "$window"; alive "map"
xdotool windowsize "$window" 600 300; alive "resize back"
xdotool mousemove --window "$window" 450 150 mousedown 1 mousemove --window "$window" 520 190 mouseup 1
alive "drag"
xdotool mousemove --window "$window" 450 150 mousedown 3 mousemove --window "$window" 400 120 mouseup 3
alive "right-drag"
xdotool windowfocus "$window"; xdotool keydown w; sleep 0.5; xdotool keyup w; alive "fly"
xdotool windowfocus "$window"; xdotool key F12
# Up to three minutes: the frame with the screenshot is cast on lavapipe or the CPU, beside the
# other tests of the run (a minute was once too little on CI's two loaded cores). A key press can
# be lost while the window is being remapped and resized, so F12 is pressed again every 15
# seconds until the file is there (the viewer numbers each one).
for k in $(seq 360); do
    ls nebula-screenshot-*.png >/dev/null 2>&1 && break
    [ $((k % 30)) -eq 0 ] && { xdotool windowfocus "$window"; xdotool key F12; }
    sleep 0.5
done
# The first one saved, under whichever number it got.
first=$(ls nebula-screenshot-*.png 2>/dev/null | head -n 1)
[ -n "$first" ] && [ "$first" != nebula-screenshot-1.png ] && mv "$first" nebula-screenshot-1.png
alive "screenshot"
kill -INT "$pid"
wait "$pid"
echo "exit $?"
