# Which wheel a corner is. The one place the corner enumeration is defined.
uint8 FL=0    # front left
uint8 FR=1    # front right
uint8 RL=2    # rear left
uint8 RR=3    # rear right
uint8 NONE=255  # not tied to one corner (vehicle- or axle-level)

uint8 id      # one of the constants above
