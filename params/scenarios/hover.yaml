name: hover
description: Hold the hover equilibrium for 20 s, starting exactly on it.
duration: 20.0            # s
controller: nlls
load: hanging
reference: {type: hold, psi: 0.0}
