"""The atlas explorer (`pendjax atlas explore`; Bokeh, the optional extra 'pendjax[explorer]').

- `nodes`: what a node shows, computed in Python (numpy): display codes, the one function that
  builds a node's columns (`node_columns`), the stored nodes of a sweep (`SweepNodes`);
- `figures`: the Bokeh map, along-axis plots and text widgets both modes share, and the
  JavaScript (`explorer.js`, package data) that puts a node on screen;
- `page`: the self-contained HTML page of an atlas (`write_explorer`);
- `live`: the Bokeh server app that computes regions between the nodes (`serve`).

It reads atlases through `pendjax.atlas` and computes live regions through `pendjax.region`;
nothing below it imports it.
"""
