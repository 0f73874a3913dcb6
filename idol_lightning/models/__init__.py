"""Networks (plain ``nn.Module``s; training logic lives in ``idol_lightning.modules``)."""
