"""Plots, a 3D viewer and an HTML report of a plan.

``figures`` draws Matplotlib figures (PNG/SVG), ``viewer`` writes a self-contained animated
3D page (Plotly), ``report`` combines both with the stage and verifier tables. Import the
submodules directly; nothing heavy is imported here.
"""
