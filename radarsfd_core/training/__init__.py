"""Training of the BEV autoencoder and the latent denoiser (library side of ``radarsfd train*``).

- :mod:`.config`: YAML configs with ``base:`` inheritance and defaults;
- :mod:`.data`: pair sources (RadarHD ``dataset_5``, a folder of npz pairs) and torch datasets;
- :mod:`.latent_cache`: encode all training pairs once with the frozen autoencoder;
- :mod:`.checkpoint`: safetensors checkpoints (model, EMA, optimizer) + JSON state with sha256s, resumable;
- :mod:`.validation`: CD / MHD on held-out training trajectories with a threshold sweep;
- :mod:`.loop`: the loop's parts (device, autocast, DDP ranks, signals, resumable data order, EMA, CSV log);
- :mod:`.trainer`: the skeleton both trainers share (resume, loader, steps, checkpoints, best, final save);
- :mod:`.train_denoiser`, :mod:`.train_autoencoder`: what differs: objective, validation, saved artefacts;
- :mod:`.train_decoder`, :mod:`.decoder_latents`: a cheaper decoder distilled against a model's frozen
  latent (the latents it learns on computed once), and the model directory assembled from it.
"""

__all__: list[str] = []
