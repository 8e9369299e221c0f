"""Controllers for the samara plant (installed as ``samara_ctrl.controllers``).

Empty for now: the LQR and NMPC designs are issue #4.
"""
