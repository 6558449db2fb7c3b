"""`swgraph ui GRAPH`: the correction loop in a browser (server.py serves static/ over the engine)."""
