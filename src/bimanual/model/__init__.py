"""The model (§II): the paddle and ball dynamics (eqs. 1–8) and the lower layer, the closed-form LQ tracking controller (eq. 9) with its Riccati recursion."""
