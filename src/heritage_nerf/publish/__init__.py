"""Documenting and publishing a project (docs/publish.md).

One module per thing a heritage archive or aggregator asks for, each a pure function from the
project's records to JSON (or ``{relative path: bytes}``) that writes nothing:

- :mod:`.paradata` -- how the model was made (inputs and their hashes, capture statistics,
  software, training settings and machine, held-out metrics, scale, transforms): ``paradata.json``;
- :mod:`.licences` -- the rights statements a publication may carry (Creative Commons,
  RightsStatements.org);
- :mod:`.metadata` -- the project as Dublin Core + Europeana EDM in JSON-LD (checked with pyld);
- :mod:`.iiif` -- a IIIF Presentation manifest with a 3D Scene (the Presentation 4 draft);
- :mod:`.oembed` -- the oEmbed answer for a project page (an iframe of the embeddable viewer);
- :mod:`.tours` -- guided tours: ordered camera steps with text, checked;
- :mod:`.records` -- a project's annotations and tours, as one dict, from the platform's store;
- :mod:`.archive` -- a BagIt archival package (folder or zip) of everything above plus the data.
"""


class PublishError(ValueError):
    """Input that cannot be published; the message says what to change."""
