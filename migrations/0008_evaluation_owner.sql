-- Who started an evaluation (the id of the API token, as recordings.owner names the token that
-- uploaded a recording): an uploader may delete what it started, an admin anything.
ALTER TABLE evaluations ADD COLUMN owner text;
