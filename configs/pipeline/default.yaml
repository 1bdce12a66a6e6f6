# EventRadar detector defaults. Units are in the key names (_us, _deg, _px, ...).
