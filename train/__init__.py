"""Training entry points (thin: the logic lives in ``agcp_mj``)."""
