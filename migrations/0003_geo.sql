-- The geospatial reads (issue 13): region statistics, comparisons and tiles ask for the frames
-- of a few evaluations inside a small area. One GiST index over (evaluation, position) answers
-- both at once; the plain GiST on geom (0001) must otherwise visit every evaluation's frames
-- in the area, and the primary key every frame of the evaluation.
CREATE EXTENSION IF NOT EXISTS btree_gist;
CREATE INDEX frames_evaluation_geom_gist ON frames USING gist (evaluation_id, geom);
