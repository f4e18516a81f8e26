"""Controllers: discrete LQR balance, swing-up laws and the switching supervisor."""
