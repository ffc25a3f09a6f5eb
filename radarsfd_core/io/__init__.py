"""Input / output: message payload layouts (messages), reading bags (bags, raw_formats, stamps), writing
bags (bag_writer), datasets on disk (datasets)."""
