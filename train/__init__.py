"""Evaluation, figures and training of vision-guidance policies (``vision-guidance`` CLI)."""
